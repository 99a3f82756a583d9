"""The reference cuer's laboratory: the simulated cuer (``performer``) and its motion-capture
corpora (``corpus``), the training of the hand, face and recognizer models (``handmodel``,
``facemodel``, ``models``, ``recognize``: the training halves of the ``codec.cuer`` modules of the
same names), their ONNX export (``onnx_export``) and the paper's report (``report``: tables and
figures). The products never import it: what they run is in ``codec.cuer``.
"""
