"""The names a recording is written and read under: application id, entity layout, timelines.

The layout (SPEC §6, documented in docs/RECORDING.md) puts every entity under its task, because
the tasks have different worlds and belief classes and a participant does several tasks in one
recording:

    /<task>/world/geoms/<geom>            Boxes3D / Capsules3D / Cylinders3D / Ellipsoids3D + Transform3D
    /<task>/world/cameras/<cam>           Transform3D + Pinhole (the frustum in the 3D view)
    /<task>/cameras/<cam>                 EncodedImage PNG (robot, human, world): each frame once
    /<task>/dialog                        TextDocument (markdown): the episode's questions -> answers
    /<task>/truth/classes                 TextDocument (static): the belief classes, bar number -> name
    /<task>/truth/<measure>               BarChart (measure: robot_belief, human_belief)
    /<task>/methods/<method>/<measure>    BarChart
    /<task>/methods/<method>/human_view   EncodedImage JPEG: a mosaic of sampled human views
    /<task>/metrics/kl/<measure>/<method> Scalars; a recursive Clear on /<task>/metrics/kl ends each episode's lines
    /<task>/metrics/key                   Points2D (static): the KL plots' colour key, one labelled dot per method
    /<task>/robot/query_gain              BarChart: an information-gain robot's expected gain per candidate query
    /<task>/robot/queries                 TextDocument (static): bar index -> query

Timelines: `step` (sequence, one global counter over the whole session) and `session_time`
(duration). The writer (`study.recording.writer`), the blueprint (`study.recording.blueprint`),
the readers (`study.recording.verify`) and the viewer (`study.recording.viewer`) share these
names; this module imports nothing, rerun included.
"""

from __future__ import annotations

APPLICATION_ID = "leapt_study"
#: The two beliefs every method reports and the recording shows (the session measures score them:
#: study.results.SESSION_MEASURES; the KL entities are named after the belief they score).
BELIEFS = ("robot_belief", "human_belief")
CAMERA_NAMES = ("robot", "human", "world")
TIMELINE_STEP, TIMELINE_TIME = "step", "session_time"
