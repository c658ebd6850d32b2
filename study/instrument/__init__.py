"""The instrument: the classifiers that read a belief's decoded views and images (what the robot
and the simulated human see), trained once per task and shared by the training checks, the
evaluation and the sessions."""
