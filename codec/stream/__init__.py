"""The cuecast stream: K layer (keys, phonemes, times) and P layer (model parameters),
packets with CRC, cross-packet Reed–Solomon and an optional MAC, look-ahead
scheduling and the decoder's reassembly. Bit-exact specification: ``docs/stream.md``.

- ``bits``, ``arith``: bit I/O and the arithmetic coder;
- ``klayer``: a K window <-> payload; a score <-> windows;
- ``player``: P layer coder (parameter tracks <-> payloads);
- ``packet``: packet format, FEC groups, MAC;
- ``scheduler``: look-ahead send times on a carrier of given capacity;
- ``reassembly``: packets -> score / tracks, with a report of good/repaired/lost.
"""
