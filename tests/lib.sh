# Shared by the test scripts (sourced): root for apt-get, and the Python tools in target/pyenv.

as_root() { if [ "$(id -u)" = 0 ]; then "$@"; else sudo "$@"; fi; }

# Installs the Debian packages given as "command:package" pairs whose command is missing.
need_packages() {
    local missing=() pair
    for pair in "$@"; do
        command -v "${pair%%:*}" >/dev/null || missing+=("${pair#*:}")
    done
    if [ ${#missing[@]} -gt 0 ]; then
        as_root apt-get update -q
        as_root apt-get install -y -q "${missing[@]}"
    fi
}

# python3 with cantools and python-can in target/pyenv; prints the interpreter's path.
pyenv() {
    if ! python3 -c 'import venv, ensurepip' 2>/dev/null; then
        as_root apt-get update -q >&2
        as_root apt-get install -y -q python3 python3-venv >&2
    fi
    local venv=target/pyenv
    [ -x "$venv/bin/python" ] || python3 -m venv "$venv" >&2
    "$venv/bin/pip" install --quiet --disable-pip-version-check cantools==45.1.0 python-can==4.6.1 >&2
    echo "$venv/bin/python"
}
