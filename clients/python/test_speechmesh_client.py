"""Runs against a live speechmeshd (started by the CTest wrapper) and a replay of a demo sentence:
the Python client rebuilds the same vertices as the C++ model does and sees every frame in order.

Environment: SPEECHMESH_PUBLISH, SPEECHMESH_CONTROL, SPEECHMESH_INGEST, SPEECHMESH_BIN (the speechmesh
tool), SPEECHMESH_AUDIO, SPEECHMESH_LABELS, SPEECHMESH_EXPECT_FRAMES, SPEECHMESH_VERTICES_NPY (the
reference: frame 10's vertices computed by the C++ code from the offline synthesis).
"""
import os
import subprocess
import sys
import threading
import unittest

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from speechmesh_client import Client, closure  # noqa: E402


class ClientTest(unittest.TestCase):
    def test_model_frames_and_vertices(self):
        env = os.environ
        c = Client(env["SPEECHMESH_PUBLISH"], env["SPEECHMESH_CONTROL"])
        model = c.model()
        self.assertEqual(model.dim, 17)
        self.assertEqual(model.basis.shape, (model.mean.size, 17))
        self.assertGreater(len(model.faces), 0)
        self.assertTrue(0 <= model.faces.max() < model.mean.shape[0])
        # The mean face for all-zero coefficients.
        np.testing.assert_allclose(model.vertices(np.zeros(17)), model.mean)
        expect = int(env["SPEECHMESH_EXPECT_FRAMES"])
        replay = [env["SPEECHMESH_BIN"], "replay", "--audio", env["SPEECHMESH_AUDIO"], "--labels",
                  env["SPEECHMESH_LABELS"], "--to", env["SPEECHMESH_INGEST"], "--stream", "py", "--speed", "0"]
        feeder = []
        frames = list(c.frames("py", count=expect, timeout_ms=20000,
                                on_subscribed=lambda: feeder.append(threading.Thread(
                                    target=subprocess.run, args=(replay,), kwargs={"check": True}))
                                or feeder[-1].start()))
        for t in feeder:
            t.join()
        self.assertEqual(len(frames), expect)
        self.assertEqual([f["seq"] for f in frames], list(range(expect)))
        ref = np.load(env["SPEECHMESH_VERTICES_NPY"])
        np.testing.assert_allclose(model.vertices(frames[10]["coeffs"]), ref, atol=1e-3)
        # Every frame carries its closure weight; the sentence's p, b and m close some frames fully.
        weights = [closure(f) for f in frames]
        self.assertTrue(all("closure" in f for f in frames))
        self.assertTrue(all(0.0 <= w <= 1.0 for w in weights))
        self.assertEqual(max(weights), 1.0)
        self.assertEqual(closure({"coeffs": []}), 0.0)
        status = c.status()
        self.assertEqual(status["type"], "status")
        self.assertTrue(any(s["stream"] == "py" for s in status["streams"]))


if __name__ == "__main__":
    unittest.main()
