"""The checksums of the node's contracts, written here from their definitions (not imported
from the Rust code): the CRC-32C of a parameter record or a route segment's record, and
can-protocol's E2E CRC-8 (SAE J1850) with its rolling counter."""


def crc32c(data):
    """CRC-32C (Castagnoli): reflected, polynomial 0x1EDC6F41, init and final XOR all ones."""
    crc = 0xFFFFFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ (0x82F63B78 if crc & 1 else 0)
    return crc ^ 0xFFFFFFFF


def crc8_sae_j1850(data):
    """CRC-8 SAE J1850: polynomial 0x1D, init and final XOR 0xFF."""
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def e2e_frame(can_id, counter, payload):
    """A protected frame's bytes: byte 0 the CRC over the ID (2 bytes, little endian) and the
    bytes after it; the counter in the low nibble of byte 1, whose high nibble and the bytes
    after carry `payload` (bytes 1.. with the counter's nibble zero)."""
    body = bytearray(payload)
    body[0] = (body[0] & 0xF0) | (counter & 0x0F)
    crc = crc8_sae_j1850(can_id.to_bytes(2, "little") + bytes(body))
    return bytes([crc]) + bytes(body)
