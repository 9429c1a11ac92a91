"""torch -> ONNX export of skill policies, discriminators and meta-policies."""
