"""The evaluation: test plans, the exact truths, one episode's measures, metrics, targets and
figures (the classifiers it reads with are the instrument, `study.instrument`)."""
