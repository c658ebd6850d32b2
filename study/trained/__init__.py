"""The trained models: training, the checks after it, the shipped format and the model store a session reads."""
