"""The stream's laboratory: generated French material and synthetic scores (``corpus``), the
training of the shipped K and P tables (``train_tables``, ``pmeasure``) and the parser's fuzzer
(``fuzz``). The stream itself is ``codec.stream``.
"""
