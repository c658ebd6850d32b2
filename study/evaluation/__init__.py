"""The evaluation: test plans, targets, classifiers (the instrument), metrics and figures."""
