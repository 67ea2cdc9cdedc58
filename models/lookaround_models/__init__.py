"""Learning for lookaround (torch on CPU): the exploration policy network and its export to ONNX."""
