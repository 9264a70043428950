"""The model-answer corpus: its base plans, layout printers and tests."""
