"""The study protocol: the file's schema check without heavy imports (`schema`), the validated
`Protocol` (`load`), its participant and robot tables (`participant_table`, `robot_table`) and
the checks that name a file, field and fix (`checks`)."""
