"""skilllib: libraries of reusable RL skills (LTS and DIAYN), their ONNX store and runtime."""

__all__: list[str] = []
