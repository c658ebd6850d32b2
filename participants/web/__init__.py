"""A person takes part in a browser: a local web server (Starlette on uvicorn) shows each step's
view, the robot's question and one button per answer, and hands the answers back to the session.

`board` holds what the page shows and what it answered (thread-safe, shared by the session thread
and the server); `app` is the HTTP app; `server` runs it in a background thread; `participant` is
the `Participant` a session asks. Nothing here imports the study: the session hands over rendered
PNG bytes and text.
"""

DEFAULT_PORT = 8765  # fixed, so that an open tab finds a restarted server at the same address
LOOPBACK = "127.0.0.1"  # where the page is served unless told otherwise
