"""Kernel modules for the HIL guest, in the order the kernel itself demands.

Each module names what it needs in the `depends=` string of its `.modinfo` section. This reads
those strings (from the `.ko` files of an unpacked kernel package, or from a fixture that lists
them), takes the closure of the modules the guest needs, and orders it so that every module
comes after its dependencies. Nothing here is a hand-written order.

    modules.py install MODDIR DEST MODULE...  copy the closure (decompressed) into DEST, with
                                              DEST/load-order, one name a line
    modules.py fixture MODDIR MODULE...       print the closure's depends= lines (a fixture)
    modules.py check SOURCE MODULE...         the order from SOURCE (a MODDIR or a fixture
                                              file) puts every module after its dependencies,
                                              and the old hand-written order fails that check

Module names are compared with '-' and '_' the same, as the kernel does.
"""
import lzma
import os
import re
import shutil
import sys

# What the guest needs: vcan and raw CAN sockets, and the virtio disk that brings results out.
NEEDED = ["vcan", "can_raw", "virtio_pci", "virtio_blk"]

# The order tests/vcan-hil/guest.sh used until Debian's 6.1.0-58 kernel broke it (virtio needs
# virtio_ring there). `check` must reject it, or the check proves nothing.
OLD_ORDER = ["can_dev", "vcan", "can", "can_raw", "virtio", "virtio_ring", "virtio_pci_modern_dev",
             "virtio_pci_legacy_dev", "virtio_pci", "virtio_blk"]


class ModuleError(Exception):
    pass


def norm(name):
    return name.replace("-", "_")


def read_ko(path):
    """The module's bytes, decompressed when Debian ships it compressed."""
    if path.endswith(".ko.xz"):
        return lzma.open(path).read()
    if path.endswith((".ko.zst", ".ko.gz")):
        raise ModuleError(f"{path}: compressed in a format this script does not unpack")
    with open(path, "rb") as f:
        return f.read()


def depends_text(data, path):
    """The `depends=` string of a module's .modinfo (NUL-separated key=value strings)."""
    found = re.findall(rb"(?:^|\x00)depends=([^\x00]*)\x00", data)
    if len(found) != 1:
        raise ModuleError(f"{path}: {len(found)} depends= strings in .modinfo, expected 1")
    return found[0].decode()


def names(depends):
    return [norm(d) for d in depends.split(",") if d]


class Kernel:
    """Modules by name with their dependencies, from an unpacked tree or a fixture."""

    def __init__(self, depends, paths=None, builtin=()):
        self.depends = depends  # name -> [name]
        self.paths = paths or {}  # name -> .ko path (tree only)
        self.builtin = set(builtin)  # names compiled into the kernel: nothing to load

    @classmethod
    def from_tree(cls, moddir):
        paths = {}
        for base, _, files in os.walk(os.path.join(moddir, "kernel")):
            for f in files:
                m = re.match(r"(.+)\.ko(\.xz|\.zst|\.gz)?$", f)
                if m:
                    paths[norm(m.group(1))] = os.path.join(base, f)
        if not paths:
            raise ModuleError(f"{moddir}: no kernel modules under kernel/")
        builtin = []
        listing = os.path.join(moddir, "modules.builtin")
        if os.path.exists(listing):
            with open(listing) as f:
                builtin = [norm(os.path.basename(l.strip()).split(".ko")[0]) for l in f if l.strip()]
        return cls({}, paths, builtin)

    @classmethod
    def from_fixture(cls, path):
        depends = {}
        with open(path) as f:
            for n, line in enumerate(f, 1):
                line = line.strip()
                if not line or line.startswith("#"):
                    continue
                m = re.match(r"(\S+?)(?:\.ko)?:\s*depends=(\S*)$", line)
                if not m:
                    raise ModuleError(f"{path}:{n}: expected 'NAME.ko: depends=A,B', got {line!r}")
                depends[norm(os.path.basename(m.group(1)))] = names(m.group(2))
        return cls(depends)

    def deps(self, name):
        if name not in self.depends:
            if name not in self.paths:
                raise ModuleError(f"module {name} is neither in this kernel's tree nor built in")
            self.depends[name] = names(self.depends_text(name))
        return self.depends[name]

    def depends_text(self, name):
        return depends_text(read_ko(self.paths[name]), self.paths[name])

    def order(self, needed):
        """The closure of `needed`, each module after its dependencies (depth first)."""
        out, state = [], {}

        def visit(name, chain):
            if name in self.builtin:
                return
            if state.get(name) == "done":
                return
            if state.get(name) == "visiting":
                raise ModuleError("dependency cycle: " + " -> ".join(chain + [name]))
            state[name] = "visiting"
            for d in self.deps(name):
                visit(d, chain + [name])
            state[name] = "done"
            out.append(name)

        for name in needed:
            visit(norm(name), [])
        return out


def violations(kernel, order):
    """Modules in `order` that come before one of their dependencies, or whose dependency is
    missing from it; empty when the order loads."""
    seen, bad = set(), []
    for name in order:
        for d in kernel.deps(name):
            if d not in seen and d not in kernel.builtin:
                bad.append(f"{name} before its dependency {d}")
        seen.add(name)
    return bad


def load(source):
    return Kernel.from_tree(source) if os.path.isdir(source) else Kernel.from_fixture(source)


def main(argv):
    cmd, args = argv[1], argv[2:]
    if cmd == "install":
        moddir, dest, needed = args[0], args[1], args[2:] or NEEDED
        kernel = Kernel.from_tree(moddir)
        order = kernel.order(needed)
        os.makedirs(dest, exist_ok=True)
        for name in order:
            with open(os.path.join(dest, name + ".ko"), "wb") as f:
                f.write(read_ko(kernel.paths[name]))
        with open(os.path.join(dest, "load-order"), "w") as f:
            f.write("".join(n + "\n" for n in order))
        print("vcan HIL: modules in load order: " + " ".join(order))
    elif cmd == "fixture":
        kernel = Kernel.from_tree(args[0])
        for name in kernel.order(args[1:] or NEEDED):
            print(f"{os.path.relpath(kernel.paths[name], args[0])}: depends={kernel.depends_text(name)}")
    elif cmd == "check":
        kernel = load(args[0])
        order = kernel.order(args[1:] or NEEDED)
        bad = violations(kernel, order)
        missing = [n for n in map(norm, args[1:] or NEEDED) if n not in order and n not in kernel.builtin]
        old = [n for n in OLD_ORDER if n in kernel.depends or n in kernel.paths]
        old_bad = violations(kernel, old)
        ok = not bad and not missing
        print(f"module order from {args[0]}: {' '.join(order)}")
        print(f"module order: every module after its dependencies: {'ok' if ok else 'FAILED'} {bad + missing}")
        if old_bad:
            print(f"module order: the old hand-written order is rejected: ok ({old_bad[0]})")
        elif os.path.isdir(args[0]):
            # A newer kernel may happen to load it; only the fixture's kernel must reject it.
            print("module order: the old hand-written order happens to load on this kernel")
        else:
            print("module order: the old hand-written order is rejected: FAILED (it passes the check)")
            ok = False
        return 0 if ok else 1
    else:
        raise ModuleError(f"unknown command {cmd!r}; see the docstring")
    return 0


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    try:
        sys.exit(main(sys.argv))
    except (ModuleError, OSError) as e:
        sys.exit(f"vcan HIL: modules: {e}")
