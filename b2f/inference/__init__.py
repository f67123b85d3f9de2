"""Generation with a trained model: ``FaceGenerator`` (``face_generator``), streaming (torch and ONNX),
style codes, out-of-range reports (``ood``), the generated-face file (``generate``) and the commands
``b2f generate`` / ``b2f style`` (``cli``)."""
