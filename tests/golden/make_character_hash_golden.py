#!/usr/bin/env python3
"""Independent reference of smiled::CharacterHash (core/include/smiled/character.h).

64-bit FNV-1a over "smiled.character", then the id's length as 8 little-endian bytes, the
id, the level's length the same way and the level, finalised with SplitMix64's output
function. Prints the values pinned in tests/core/character_test.cpp.
"""
M = (1 << 64) - 1
PRIME = 0x100000001B3


def fnv(h, data):
    for c in data:
        h ^= c
        h = (h * PRIME) & M
    return h


def length(h, n):
    for i in range(8):
        h ^= (n >> (8 * i)) & 0xFF
        h = (h * PRIME) & M
    return h


def mix(z):
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & M
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & M
    return z ^ (z >> 31)


def character_hash(character_id, level):
    h = fnv(0xCBF29CE484222325, b"smiled.character")
    h = length(h, len(character_id))
    h = fnv(h, character_id)
    h = length(h, len(level))
    h = fnv(h, level)
    return mix(h)


if __name__ == "__main__":
    for cid, level in [(b"hero", b"High"), (b"", b""), (b"ab", b"c"), (b"a", b"bc"),
                       ("señora".encode(), b"None")]:
        print(f'{{"{cid.decode()}", "{level.decode()}", 0x{character_hash(cid, level):016x}ULL}},')
