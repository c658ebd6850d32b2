"""The web participant's default texts (a protocol may give its own)."""

CONSENT = ("You are invited to take part in a study of how a robot infers what a person can see. "
           "You will answer a robot's questions about what you see from your seat, by clicking or "
           "pressing keys. It takes about 15 minutes. Your answers and how long each took are saved "
           "under a participant id, not your name. You may stop at any time without giving a reason; "
           "tell the experimenter if you want your answers removed.")
DEBRIEF = ("Thank you for taking part. Every answer you gave is saved. The robot used your answers "
           "to work out what you could see; the study compares how well different robot models do "
           "that. Please tell the experimenter that you have finished. You may close this page.")
