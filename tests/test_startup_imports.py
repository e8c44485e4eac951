"""Each node imports what its mode needs: the simulator-source detector (twelve of them in the experiment's
graph) neither OpenCV, numba, the renderer nor scipy's splines, which only the cameras, depth detectors and the
sim use; a graph's start-up pays each import once per process."""

import subprocess

from helpers import PYTHON

HEAVY = ("cv2", "numba", "scipy.interpolate", "scipy.optimize", "af_perception.render", "af_sim.actions")


def loaded_after(code: str) -> list[str]:
    probe = f"import sys\n{code}\nprint(sorted(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([PYTHON, "-c", probe], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return eval(out.stdout.strip().splitlines()[-1])


def test_the_simulator_detector_imports_no_renderer_numba_or_splines():
    # What a detector with source sim runs at start-up: its module, the scene for its geometry, the ground truth.
    code = (
        "from af_perception import detector_node\nfrom af_perception.scene import SimScene\n"
        "from af_perception.ground_truth import ground_truth\nimport numpy as np\n"
        "with SimScene('multi', 'fixed') as scene:\n"
        "    ground_truth(scene.geometry, 30, np.zeros(3), np.ones(3))"
    )
    assert loaded_after(code) == []


def test_the_depth_detector_still_loads_its_parts():
    assert loaded_after("from af_perception.observer_detector import ObserverDetector") == ["cv2", "numba"]
