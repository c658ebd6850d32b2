"""The real Rerun viewer, headless: every view of the default layout draws without complaint.

Needs a Vulkan adapter; on Debian a software one (lavapipe) comes with
`apt-get install -y mesa-vulkan-drivers`. Skipped, with that command as the reason, only when no
Vulkan driver is installed (the viewer then panics "No graphics adapter was found").
"""

from __future__ import annotations

import glob
import os

import pytest
from test_recording import TASKS, write_session  # tests/ is on sys.path (no package)

from study.recording.viewer import viewer_check

ICD_DIRS = ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d")


def _vulkan_driver_installed() -> bool:
    if os.environ.get("VK_ICD_FILENAMES") or os.environ.get("VK_DRIVER_FILES"):
        return True
    return any(glob.glob(f"{d}/*.json") for d in ICD_DIRS)


@pytest.mark.skipif(not _vulkan_driver_installed(),
                    reason="no Vulkan driver for the headless Rerun viewer; apt-get install -y mesa-vulkan-drivers")
def test_every_view_visualises(tmp_path):
    path = tmp_path / "P01.rrd"
    write_session(path)
    reports = viewer_check(path, screenshot_dir=tmp_path, port=9881)
    for task in TASKS:
        views = [v for v in reports if f"(/{task}/" in v]
        assert len(views) >= 20, f"{task}: only {len(views)} views came up: {views}"
        assert (tmp_path / f"{task}.png").stat().st_size > 10_000
    failed = {v: r for v, r in reports.items() if r}
    assert not failed, f"views that failed to visualise: {failed}"
