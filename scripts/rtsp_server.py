#!/usr/bin/python3
"""A real RTSP server on loopback for the live-input tests, built on GStreamer's RTSP server.

Run it with Debian's Python (``/usr/bin/python3``, which has PyGObject), not the project's venv:

  /usr/bin/python3 scripts/rtsp_server.py serve --port 8554 pano_1=pano_1.mp4 pano_2=pano_2.mp4
      serves each H.264 MP4 as rtsp://127.0.0.1:8554/<name>, looping forever at the video's frame
      rate (``--port 0`` picks a free port). One line ``serving <url>`` per stream is printed on
      stdout once the server listens; SIGTERM or SIGINT stops it.
  /usr/bin/python3 scripts/rtsp_server.py encode --fps 10 runs/demo/frames/pano_1 pano_1.mp4
      makes an H.264 MP4 (OpenH264, a key frame every second or every --gop frames) from the numbered PNG frames of a
      rendered dataset (``<frame:06d>.png`` from 000000).
  /usr/bin/python3 scripts/rtsp_server.py check
      prints the Debian packages that are missing (nothing when all are there); exit status 1 if any.

Each stream is a live pipeline ``appsrc ! h264parse ! rtph264pay`` shared by all its clients; a
feeder thread reads the file's H.264 access units (``filesrc ! qtdemux ! h264parse ! appsink``),
re-times them at the frame rate and starts the file over at its end. The video is passed through
as it is (no re-encoding), with SPS/PPS repeated before every key frame so a client can join at
any key frame. Packages (Debian 12): python3-gi, python3-gst-1.0, gir1.2-gst-rtsp-server-1.0,
gstreamer1.0-plugins-base, gstreamer1.0-plugins-good, gstreamer1.0-plugins-bad (``check`` lists
what is missing; scripts/test.sh installs it when run as root).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path

# What each piece needs, and the Debian package that brings it: Python modules, GObject
# introspection namespaces, GStreamer elements.
MODULES = [("gi", "python3-gi"), ("gi.overrides.Gst", "python3-gst-1.0")]
NAMESPACES = [("Gst", "gir1.2-gstreamer-1.0"), ("GstRtspServer", "gir1.2-gst-rtsp-server-1.0")]
ELEMENTS = [
    ("appsrc", "gstreamer1.0-plugins-base"),
    ("appsink", "gstreamer1.0-plugins-base"),
    ("videoconvert", "gstreamer1.0-plugins-base"),
    ("qtdemux", "gstreamer1.0-plugins-good"),
    ("mp4mux", "gstreamer1.0-plugins-good"),
    ("rtph264pay", "gstreamer1.0-plugins-good"),
    ("pngdec", "gstreamer1.0-plugins-good"),
    ("multifilesrc", "gstreamer1.0-plugins-good"),
    ("h264parse", "gstreamer1.0-plugins-bad"),
    ("openh264enc", "gstreamer1.0-plugins-bad"),
]


def missing_packages() -> list[str]:
    """The Debian packages this script needs and cannot find (no repeats, in install order)."""
    import importlib.util

    everything = [package for _, package in MODULES + NAMESPACES + ELEMENTS]
    missing = [
        package for module, package in MODULES if importlib.util.find_spec(module.split(".")[0]) is None
    ]
    if missing:  # without PyGObject nothing else can be looked at
        return list(dict.fromkeys(everything))
    if importlib.util.find_spec("gi.overrides.Gst") is None:
        missing.append("python3-gst-1.0")
    import gi

    for namespace, package in NAMESPACES:
        try:
            gi.require_version(namespace, "1.0")
        except ValueError:
            missing.append(package)
    if "gir1.2-gstreamer-1.0" in missing:
        return list(dict.fromkeys(missing + [package for _, package in ELEMENTS]))
    from gi.repository import Gst

    Gst.init(None)
    missing += [package for element, package in ELEMENTS if Gst.ElementFactory.find(element) is None]
    return list(dict.fromkeys(missing))


def _gst():
    import gi

    gi.require_version("Gst", "1.0")
    gi.require_version("GstRtspServer", "1.0")
    from gi.repository import GLib, Gst, GstRtspServer

    Gst.init(None)
    return GLib, Gst, GstRtspServer


def h264_reader(Gst, path: Path):
    """A pipeline that hands out the H.264 access units of an MP4 file at its appsink ``sink``."""
    location = str(path).replace("\\", "\\\\").replace('"', '\\"')
    return Gst.parse_launch(
        f'filesrc location="{location}" ! qtdemux ! h264parse config-interval=-1 ! '
        "video/x-h264,stream-format=byte-stream,alignment=au ! "
        "appsink name=sink sync=false max-buffers=4"
    )


def probe(Gst, path: Path) -> str | None:
    """None when the file yields H.264 frames; else why not (one line)."""
    reader = h264_reader(Gst, path)
    reader.set_state(Gst.State.PLAYING)
    try:
        sample = reader.get_by_name("sink").emit("try-pull-sample", 10 * Gst.SECOND)
        if sample is not None:
            return None
        message = reader.get_bus().pop_filtered(Gst.MessageType.ERROR)
        detail = message.parse_error()[0].message if message is not None else "no frame within 10 s"
        return f"{path}: not an H.264 MP4 ({detail})"
    finally:
        reader.set_state(Gst.State.NULL)


class Feeder(threading.Thread):
    """Pushes one video file's H.264 access units into a media's appsrc at the frame rate, looping.

    Stops when the media is unprepared (its last client left) or the appsrc refuses data.
    """

    def __init__(self, Gst, path: Path, appsrc):
        super().__init__(name=f"feeder-{path.name}", daemon=True)
        self.Gst = Gst
        self.path = path
        self.appsrc = appsrc
        self.stopped = threading.Event()
        self.started = threading.Event()  # the appsrc has asked for data: its pipeline runs
        appsrc.connect("need-data", lambda _src, _length: self.started.set())

    def run(self) -> None:
        Gst = self.Gst
        reader = h264_reader(Gst, self.path)
        sink = reader.get_by_name("sink")
        reader.set_state(Gst.State.PLAYING)
        frame_s, next_t, caps_set = 0.1, time.monotonic(), False
        try:
            while not self.started.wait(0.1):  # data pushed before the media runs is refused
                if self.stopped.is_set():
                    return
            while not self.stopped.is_set():
                sample = sink.emit("try-pull-sample", Gst.SECOND // 2)
                if sample is None:
                    if sink.get_property("eos"):  # start the file over
                        flags = Gst.SeekFlags.FLUSH | Gst.SeekFlags.KEY_UNIT
                        if not reader.seek_simple(Gst.Format.TIME, flags, 0):
                            print(f"rtsp_server: {self.path}: cannot loop (seek failed)", file=sys.stderr)
                            break
                    continue
                if not caps_set:
                    caps = sample.get_caps()
                    ok, num, den = caps.get_structure(0).get_fraction("framerate")
                    if ok and num > 0:
                        frame_s = den / num
                    self.appsrc.set_property("caps", caps)
                    caps_set = True
                buffer = sample.get_buffer().copy()
                buffer.pts = buffer.dts = Gst.CLOCK_TIME_NONE  # appsrc stamps it (do-timestamp)
                buffer.duration = int(frame_s * Gst.SECOND)
                delay = next_t - time.monotonic()
                if delay > 0 and self.stopped.wait(delay):
                    break
                next_t = max(next_t + frame_s, time.monotonic() - frame_s)
                if self.appsrc.emit("push-buffer", buffer) != Gst.FlowReturn.OK:
                    break
        finally:
            reader.set_state(Gst.State.NULL)


def serve(host: str, port: int, streams: dict[str, Path]) -> int:
    GLib, Gst, GstRtspServer = _gst()
    for path in streams.values():
        problem = probe(Gst, path)
        if problem:
            print(f"rtsp_server: {problem}", file=sys.stderr)
            return 1
    server = GstRtspServer.RTSPServer()
    server.set_address(host)
    server.set_service(str(port))
    mounts = server.get_mount_points()
    for name, path in streams.items():
        factory = GstRtspServer.RTSPMediaFactory()
        factory.set_launch(
            "( appsrc name=src is-live=true do-timestamp=true format=time ! "
            "h264parse config-interval=-1 ! rtph264pay name=pay0 pt=96 config-interval=-1 )"
        )
        factory.set_shared(True)

        def configure(_factory, media, path=path):
            appsrc = media.get_element().get_by_name("src")
            feeder = Feeder(Gst, path, appsrc)
            media.connect("unprepared", lambda _media: feeder.stopped.set())
            feeder.start()

        factory.connect("media-configure", configure)
        mounts.add_factory(f"/{name}", factory)
    if server.attach(None) == 0:
        print(f"rtsp_server: cannot listen on {host}:{port}", file=sys.stderr)
        return 1
    bound = server.get_bound_port()
    for name in streams:
        print(f"serving rtsp://{host}:{bound}/{name}", flush=True)
    loop = GLib.MainLoop()
    for signum in (signal.SIGINT, signal.SIGTERM):
        GLib.unix_signal_add(GLib.PRIORITY_DEFAULT, signum, loop.quit)
    loop.run()
    return 0


def encode(frames: Path, out: Path, fps: int, gop: int) -> int:
    _, Gst, _ = _gst()
    first = frames / "000000.png"
    if not first.is_file():
        print(f"rtsp_server: {first}: no such frame (expected <frame:06d>.png from 000000)", file=sys.stderr)
        return 1
    out.parent.mkdir(parents=True, exist_ok=True)
    pipeline = Gst.parse_launch(
        f'multifilesrc location="{frames}/%06d.png" index=0 caps="image/png,framerate={fps}/1" ! '
        "pngdec ! videoconvert ! video/x-raw,format=I420 ! "
        f"openh264enc gop-size={gop} complexity=low ! h264parse ! mp4mux ! "
        f'filesink location="{out}"'
    )
    pipeline.set_state(Gst.State.PLAYING)
    message = pipeline.get_bus().timed_pop_filtered(
        120 * Gst.SECOND, Gst.MessageType.EOS | Gst.MessageType.ERROR
    )
    pipeline.set_state(Gst.State.NULL)
    if message is None or message.type == Gst.MessageType.ERROR:
        detail = message.parse_error()[0].message if message is not None else "timed out"
        print(f"rtsp_server: encoding {frames} failed: {detail}", file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    serve_cmd = commands.add_parser("serve", help="serve H.264 MP4 files over RTSP, looping")
    serve_cmd.add_argument("--host", default="127.0.0.1")
    serve_cmd.add_argument("--port", type=int, default=8554, help="0 picks a free port")
    serve_cmd.add_argument("streams", nargs="+", metavar="NAME=VIDEO.mp4")
    encode_cmd = commands.add_parser("encode", help="make an H.264 MP4 from numbered PNG frames")
    encode_cmd.add_argument("--fps", type=int, default=10)
    encode_cmd.add_argument("--gop", type=int, help="frames from one key frame to the next (default: fps)")
    encode_cmd.add_argument("frames", type=Path, help="folder of <frame:06d>.png")
    encode_cmd.add_argument("out", type=Path)
    commands.add_parser("check", help="print the missing Debian packages")
    args = parser.parse_args(argv)
    if args.command == "check":
        missing = missing_packages()
        if missing:
            print(" ".join(missing))
        return 1 if missing else 0
    missing = missing_packages()
    if missing:
        print(f"rtsp_server: missing Debian packages: {' '.join(missing)}", file=sys.stderr)
        return 2
    if args.command == "encode":
        return encode(args.frames, args.out, args.fps, args.gop or args.fps)
    streams: dict[str, Path] = {}
    for item in args.streams:
        name, sep, video = item.partition("=")
        if not sep or not name or not video or "/" in name:
            parser.error(f"{item!r}: expected NAME=VIDEO.mp4")
        if not Path(video).is_file():
            parser.error(f"{video}: no such video file")
        streams[name] = Path(video)
    return serve(args.host, args.port, streams)


if __name__ == "__main__":
    sys.exit(main())
