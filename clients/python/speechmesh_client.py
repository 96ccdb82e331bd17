"""A Python subscriber for speechmeshd: fetches the face model over the control endpoint, subscribes to
the frames of a stream, and reconstructs vertices (mean + basis @ coeffs) with numpy.

Needs Debian's python3-zmq, python3-msgpack and python3-numpy. Wire format: docs/protocol.md.

    from speechmesh_client import Client
    c = Client("tcp://127.0.0.1:5570", "tcp://127.0.0.1:5572")
    model = c.model()                       # D, fps, mean (N x 3), basis (3N x D), faces (F x 3), landmarks
    for frame in c.frames("default", count=50):
        vertices = model.vertices(frame["coeffs"])   # N x 3
        shut = closure(frame)                        # 1: lips held shut at a p/b/m, 0: untouched
"""
import struct
import sys

import msgpack
import numpy as np
import zmq

PROTOCOL_VERSION = 1


def closure(frame):
    """A frame's bilabial closure weight in [0, 1]; 0 for a frame of an older daemon, which has none."""
    return float(frame.get("closure", 0.0))


class Model:
    """The face model of a model reply: vertices(coeffs) rebuilds the mesh of one frame."""

    def __init__(self, reply):
        if reply.get("v") != PROTOCOL_VERSION or reply.get("type") != "model":
            raise ValueError("not a version-1 model reply: %r" % (reply.get("type"),))
        self.dim = int(reply["D"])
        self.fps = float(reply["fps"])
        n = int(reply["vertices"])
        self.mean = np.frombuffer(reply["mean"], dtype="<f4").reshape(n, 3)
        self.basis = np.frombuffer(reply["basis"], dtype="<f4").reshape(3 * n, self.dim)
        self.faces = np.frombuffer(reply["faces"], dtype="<i4").reshape(-1, 3)
        self.landmarks = dict(reply["landmarks"])
        self.sha256 = reply["sha256"]
        self.lookahead_ms = float(reply["lookahead_ms"])

    def vertices(self, coeffs):
        y = np.asarray(coeffs, dtype=np.float32)
        if y.shape != (self.dim,):
            raise ValueError("expected %d coefficients, got %s" % (self.dim, y.shape))
        return self.mean + (self.basis @ y).reshape(-1, 3)


class Client:
    def __init__(self, publish="tcp://127.0.0.1:5570", control="tcp://127.0.0.1:5572", timeout_ms=5000):
        self.publish = publish
        self.control = control
        self.timeout_ms = timeout_ms
        self.ctx = zmq.Context.instance()

    def request(self, message):
        s = self.ctx.socket(zmq.REQ)
        s.setsockopt(zmq.LINGER, 0)
        s.setsockopt(zmq.RCVTIMEO, self.timeout_ms)
        s.connect(self.control)
        try:
            s.send(msgpack.packb(dict(message, v=PROTOCOL_VERSION)))
            reply = msgpack.unpackb(s.recv(), raw=False)
        finally:
            s.close()
        if reply.get("type") == "error":
            raise RuntimeError("speechmeshd: " + reply.get("error", "?"))
        return reply

    def model(self):
        return Model(self.request({"type": "model"}))

    def status(self):
        return self.request({"type": "status"})

    def say(self, text, voice=None):
        m = {"type": "say", "text": text}
        if voice:
            m["voice"] = voice
        return self.request(m)

    def frames(self, stream, count=None, timeout_ms=None, on_subscribed=None):
        """Yields frame dicts of `stream` (seq, t_media, coeffs, closure, ...) in order; stops after `count`
        frames or when nothing arrives for `timeout_ms`. `on_subscribed` is called once the subscription
        is live (the first message has arrived, or half a second has passed)."""
        s = self.ctx.socket(zmq.SUB)
        s.setsockopt(zmq.LINGER, 0)
        s.setsockopt(zmq.RCVHWM, 100000)
        s.setsockopt(zmq.RCVTIMEO, timeout_ms or self.timeout_ms)
        s.setsockopt(zmq.SUBSCRIBE, ("frame." + stream).encode())
        s.setsockopt(zmq.SUBSCRIBE, ("status." + stream).encode())
        s.connect(self.publish)
        n = 0
        live = False
        try:
            # A subscription takes a moment to reach the publisher: it is live at the first message, or
            # after half a second when the stream does not exist yet.
            if not s.poll(500):
                live = True
                if on_subscribed:
                    on_subscribed()
            while count is None or n < count:
                try:
                    topic, payload = s.recv_multipart()
                except zmq.Again:
                    return
                if not live:
                    live = True
                    if on_subscribed:
                        on_subscribed()
                m = msgpack.unpackb(payload, raw=False)
                if m.get("v") != PROTOCOL_VERSION:
                    continue
                if m.get("type") == "frame" and m.get("stream") == stream:
                    n += 1
                    yield m
        finally:
            s.close()


def main(argv):
    import argparse

    p = argparse.ArgumentParser(description="Print frames of a speechmeshd stream with its mouth opening")
    p.add_argument("--publish", default="tcp://127.0.0.1:5570")
    p.add_argument("--control", default="tcp://127.0.0.1:5572")
    p.add_argument("--stream", default="default")
    p.add_argument("--count", type=int, default=50)
    a = p.parse_args(argv)
    c = Client(a.publish, a.control)
    model = c.model()
    up, lo = model.landmarks.get("upper_lip"), model.landmarks.get("lower_lip")
    for f in c.frames(a.stream, a.count):
        v = model.vertices(f["coeffs"])
        opening = float(np.linalg.norm(v[up] - v[lo])) if up is not None and lo is not None else float("nan")
        print("seq %6d  t %8.2f s  mouth opening %.3f  closure %.2f"
              % (f["seq"], f["t_media"], opening, closure(f)))


if __name__ == "__main__":
    main(sys.argv[1:])
