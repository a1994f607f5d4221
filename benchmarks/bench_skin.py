"""Skin benchmark: the per-call cost of each stage of the simulation's skin chain against
the numpy implementation it replaced, frame decoding throughput (pad-samples/s) against the
naive parser a user would write (``struct`` per frame + a pure-Python CRC loop), the touch
decoder's cost, and the end-to-end pty link at 1 kHz (frame loss, latency).

    python benchmarks/bench_skin.py [--quick]

Standalone (no pytest); finishes in < 60 s (``--quick``: about 15 s). The numpy versions
are the frozen copies in ``tests/skin/reference_*.py`` (the test oracles).
"""

from __future__ import annotations

import argparse
import struct
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from safetouch.skin.calibration import SkinCalibration
from safetouch.skin.protocol import (
    CRC_INIT,
    CRC_POLY,
    HEADER_SIZE,
    SYNC,
    FrameDecoder,
    encode_frame,
)

TARGET = 1e6  # pad-samples/s, issue 5


# -- the naive alternative -------------------------------------------------------------------
def _crc_table() -> list[int]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ CRC_POLY) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
        table.append(crc)
    return table


_TABLE = _crc_table()


def crc16_table_py(data: bytes) -> int:
    """CRC-16/CCITT-FALSE, table-driven pure Python (what one writes without crcmod)."""
    crc = CRC_INIT
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ _TABLE[((crc >> 8) ^ b) & 0xFF]
    return crc


def naive_parse(buf: bytes) -> list[tuple[int, int, tuple[int, ...]]]:
    """A straightforward per-frame parser: find sync, struct.unpack, Python CRC."""
    out = []
    pos = 0
    n_buf = len(buf)
    while True:
        i = buf.find(SYNC, pos)
        if i < 0 or n_buf - i < HEADER_SIZE:
            break
        _sync, ver, pads, seq, stamp, _status = struct.unpack_from("<HBBHIH", buf, i)
        size = HEADER_SIZE + 13 * pads + 2
        if ver != 1 or pads == 0 or n_buf - i < size:
            pos = i + 1
            continue
        (crc,) = struct.unpack_from("<H", buf, i + size - 2)
        if crc16_table_py(buf[i + 2 : i + size - 2]) != crc:
            pos = i + 1
            continue
        channels = struct.unpack_from(f"<{6 * pads}H", buf, i + HEADER_SIZE)
        out.append((seq, stamp, channels))
        pos = i + size
    return out


# -- per-call costs against the numpy implementation ---------------------------------------
def per_call_us(fn: Callable[[], object], calls: int, rounds: int) -> float:
    """Best over ``rounds`` of the mean time of ``calls`` calls (µs)."""
    fn()  # warm-up (compilation, caches)
    best = np.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return float(best * 1e6)


def bench_calls(quick: bool) -> list[tuple[str, float, float, float | None]]:
    """(stage, µs now, µs numpy, target µs) for 32 pads, as the simulation calls them."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "skin"))
    import reference_cuff
    import reference_pad_model
    import reference_protocol
    import reference_touch

    import safetouch
    from safetouch.skin.cuff import SkinLayout, surface_to_pad
    from safetouch.skin.protocol import Frame
    from safetouch.skin.readings import PadArrays
    from safetouch.skin.simulated_skin import SimulatedSkin
    from safetouch.skin.touch import TouchDecoder

    layout = SkinLayout.from_cuffs(safetouch.load_robot("cora").description.cuffs)
    p = layout.pad_count
    calls, rounds = (300, 5) if quick else (2000, 9)
    rows: list[tuple[str, float, float, float | None]] = []

    def row(name: str, new: Callable[[], object], old: Callable[[], object], target: float | None,
            scale: int = 1) -> None:  # fmt: skip
        n = max(calls // scale, 5)
        rows.append((name, per_call_us(new, n, rounds), per_call_us(old, n, rounds), target))

    # pad model
    touch_force = np.where(np.arange(p) % 5 == 0, 5.0, 0.0)
    u = np.full(p, 0.4)
    v = np.full(p, 0.6)
    zeros = np.zeros(p)
    new_skin, old_skin = SimulatedSkin(p, seed=1), reference_pad_model.ReferenceSkin(p, seed=1)
    row("SimulatedSkin.step, idle", lambda: new_skin.step(u, v, zeros),
        lambda: old_skin.step(u, v, zeros), 15.0)  # fmt: skip
    row("SimulatedSkin.step, 1 pad in 5 touched", lambda: new_skin.step(u, v, touch_force),
        lambda: old_skin.step(u, v, touch_force), 15.0)  # fmt: skip
    # frames: encode one, decode two
    chans = [new_skin.step(u, v, touch_force if k > 600 else zeros) for k in range(900)]
    row("encode_frame", lambda: encode_frame(7, 7000, chans[0]),
        lambda: reference_protocol.encode_frame(7, 7000, chans[0]), 5.0)  # fmt: skip
    two = encode_frame(1, 1000, chans[0]) + encode_frame(2, 2000, chans[1])
    new_dec, old_dec = FrameDecoder(p), reference_protocol.ReferenceFrameDecoder(p)
    row("FrameDecoder.feed, 2 frames", lambda: new_dec.feed(two), lambda: old_dec.feed(two), 15.0)
    # touch decoding: after the start baseline, 2 frames per control cycle (and a backlog)
    cal = SkinCalibration.nominal(p)
    status = np.zeros(p, dtype=np.uint8)
    frames = [Frame(k, 1000 * k, 0, c, status) for k, c in enumerate(chans)]
    new_td, old_td = TouchDecoder(cal), reference_touch.ReferenceTouchDecoder(cal)
    for d in (new_td, old_td):
        d.update_frames(frames[:600])
    idle, touched = frames[500:502], frames[700:702]
    row("TouchDecoder.update_frames, 2 idle", lambda: new_td.update_frames(idle),
        lambda: old_td.update_frames(idle), 40.0)  # fmt: skip
    row("TouchDecoder.update_frames, 2 touched", lambda: new_td.update_frames(touched),
        lambda: old_td.update_frames(touched), 40.0)  # fmt: skip
    backlog = frames[600:700]
    row("TouchDecoder.update_frames, 100 touched", lambda: new_td.update_frames(backlog),
        lambda: old_td.update_frames(backlog), None, scale=50)  # fmt: skip
    # contacts on the cuffs
    none = PadArrays(np.zeros(p, bool), zeros, zeros, zeros, np.zeros(p, np.int64), True)
    hit = np.zeros(p, dtype=bool)
    hit[[2, 5]] = True  # two pads of the upper-arm cuff
    one = PadArrays(hit, u, v, hit * 3.0, np.zeros(p, np.int64), True)
    row("SkinLayout.contacts, nothing touched", lambda: layout.contacts(none, 1.0),
        lambda: reference_cuff.contacts(layout, none, 1.0), 5.0)  # fmt: skip
    row("SkinLayout.contacts, one cuff (2 pads)", lambda: layout.contacts(one, 1.0),
        lambda: reference_cuff.contacts(layout, one, 1.0), 30.0)  # fmt: skip
    cuff = layout.cuffs[0]
    point = cuff.origin + 0.5 * cuff.length * cuff.axis + cuff.radius * cuff.zero
    point = point[None] + 0.001
    row("surface_to_pad, 1 point", lambda: surface_to_pad(cuff, point),
        lambda: reference_cuff.surface_to_pad(cuff, point), 10.0)  # fmt: skip
    return rows


# -- the chain of one board tick ----------------------------------------------------------------
def bench_tick(quick: bool) -> list[tuple[str, int, float, float]]:
    """The skin chain of one board tick in a simulation (``SkinBridge.sense`` after a
    physics step, then ``SkinBridge.read``: pad model → frame → bytes → frame decoder →
    touch decoder → contacts), fig8 (CORA, 32 pads) at rest (t = 0.3 s, nobody touching)
    and while the person presses the upper arm (t = 1.0 s): (scene, contacts, µs per
    tick — the minimum over blocks of 20 ticks of their mean, and the median)."""
    from safetouch.sim.runner import Simulation
    from safetouch.sim.scenario import load_scenario

    sim = Simulation(load_scenario("fig8"), seed=0)
    skin, d = sim.skin, sim.data
    blocks, size = (100, 20) if quick else (300, 20)

    def block() -> float:
        t0 = time.perf_counter_ns()
        for _ in range(size):
            skin.sense(d)
            skin.read()
        return (time.perf_counter_ns() - t0) / size / 1e3

    rows = []
    for scene, until in (("fig8 at rest", 0.3), ("fig8 pressed", 1.0)):
        while d.time < until:
            sim.cycle()
        contacts = len(sim.contacts)
        for _ in range(10):
            block()
        times = [block() for _ in range(blocks)]
        rows.append((scene, contacts, min(times), float(np.median(times))))
    return rows


# -- measurements ----------------------------------------------------------------------------
def stream(pads: int, frames: int) -> bytes:
    rng = np.random.default_rng(0)
    ch = rng.integers(0, 4096, (frames, pads, 6))
    return b"".join(encode_frame(k, 1000 * k, ch[k]) for k in range(frames))


def best_time(fn, repeat: int) -> float:  # type: ignore[no-untyped-def]
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return float(best)


def bench_decoding(quick: bool) -> list[tuple[str, int, float, float]]:
    rows = []
    frames = 2000 if quick else 10000
    naive_frames = 300 if quick else 2000
    for pads in (16, 32, 64):
        data = stream(pads, frames)
        chunks = [data[i : i + 4096] for i in range(0, len(data), 4096)]

        def vec_big(data: bytes = data) -> None:
            FrameDecoder().feed_batch(data)

        def vec_chunks(chunks: list[bytes] = chunks) -> None:
            d = FrameDecoder()
            for c in chunks:
                d.feed_batch(c)

        def frames_chunks(chunks: list[bytes] = chunks) -> None:
            d = FrameDecoder()
            for c in chunks:
                d.feed(c)

        small = stream(pads, naive_frames)
        assert len(naive_parse(small)) == naive_frames
        assert sum(len(b) for b in FrameDecoder().feed_batch(data)) == frames
        t_naive = best_time(lambda s=small: naive_parse(s), 1 if quick else 2) / naive_frames
        for name, fn in (
            ("vectorised, one buffer", vec_big),
            ("vectorised, 4 kB reads", vec_chunks),
            ("Frame objects, 4 kB reads", frames_chunks),
        ):
            t = best_time(fn, 2 if quick else 3) / frames
            rows.append((name, pads, pads / t, t_naive / t))
        rows.append(("naive struct + Python CRC", pads, pads / t_naive, 1.0))
    return rows


def bench_touch(quick: bool) -> list[tuple[str, int, int, float, float]]:
    from safetouch.skin.simulated_skin import SimulatedSkin
    from safetouch.skin.touch import TouchDecoder

    rows = []
    n = 512 if quick else 2048
    for scene in ("idle", "1 pad in 5 touched"):
        for pads in (16, 32, 64):
            skin = SimulatedSkin(pads, seed=1)
            touched = scene != "idle"
            force = np.where((np.arange(pads) % 5 == 0) & touched, 5.0, 0.0)
            chans = [skin.step(0.4, 0.6, force if k > 600 else 0.0) for k in range(n + 600)]
            block = np.stack(chans[600:])
            for size in (1, 8, 32):
                dec = TouchDecoder(SkinCalibration.nominal(pads))
                dec.update_batch(np.stack(chans[:600]))
                t0 = time.perf_counter()
                if size == 1:
                    for c in chans[600:]:
                        dec.update_arrays(c)
                else:
                    for i in range(0, n, size):
                        dec.update_batch(block[i : i + size])
                t = (time.perf_counter() - t0) / n
                rows.append((scene, pads, size, t * 1e6, pads / t))
    return rows


def bench_pty(seconds: float) -> dict[str, float]:
    import safetouch
    from safetouch.skin.cuff import SkinLayout
    from safetouch.skin.serial_link import BoardProcess, BoardSpec, SerialReader
    from safetouch.skin.touch import TouchDecoder

    layout = SkinLayout.from_cuffs(safetouch.load_robot("cora").description.cuffs)
    p = layout.pad_count
    dec = TouchDecoder(SkinCalibration.nominal(p))
    seqs: list[int] = []
    lat: list[float] = []
    with BoardProcess(BoardSpec(p, period=0.5, idle=0.6, fifo_bytes=512 * 1024)) as board:
        reader = SerialReader(board.port_name, pad_count=p).start()
        try:
            end = time.perf_counter() + seconds
            while time.perf_counter() < end:
                tf = reader.get(0.1)
                if tf is None:
                    continue
                items = [tf, *reader.get_all()]  # decode what has arrived as one batch
                batch = dec.update_frames([i.frame for i in items])
                for j, item in enumerate(items):
                    seqs.append(item.frame.seq)
                    if layout.contacts(batch.row(j), item.frame.stamp_us * 1e-6):
                        lat.append(time.perf_counter() - board.write_times[item.frame.seq])
            status = reader.status
        finally:
            reader.stop()
        dropped = board.frames_dropped
    la = np.array(lat) * 1e3
    return {
        "seconds": seconds,
        "received": len(seqs),
        "lost": (seqs[-1] - seqs[0] + 1) - len(seqs) if seqs else -1,
        "gaps": status.decoder.gaps,
        "crc": status.decoder.crc_errors,
        "dropped": dropped,
        "median_ms": float(np.median(la)),
        "p99_ms": float(np.percentile(la, 99)),
        "max_ms": float(la.max()),
        "n_lat": la.size,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--quick", action="store_true", help="small sizes, 2 s pty run")
    ap.add_argument("--pty-seconds", type=float, default=None, help="pty run length (s)")
    ap.add_argument("--tick", action="store_true", help="only the chain of one board tick")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()

    print("the skin chain of one board tick (sense + read, 32 pads; µs, blocks of 20 ticks)")
    print(f"{'scene':20s} {'contacts':>8s} {'min':>8s} {'median':>8s}")
    for scene, contacts, best, median in bench_tick(args.quick):
        print(f"{scene:20s} {contacts:8d} {best:8.1f} {median:8.1f}")
    if args.tick:
        return 0
    print()

    print("per-call cost of the simulation's skin chain, 32 pads (µs per call, best of rounds)")
    print(f"{'stage':42s} {'now':>8s} {'numpy':>9s} {'× faster':>9s} {'target':>8s}")
    for name, new, old, target in bench_calls(args.quick):
        goal = "" if target is None else f"≤ {target:g}" + (" ok" if new <= target else " MISS")
        print(f"{name:42s} {new:8.1f} {old:9.1f} {old / new:9.1f} {goal:>8s}")
    print()
    print("skin frame decoding (pad-samples/s; 1 pad-sample = one pad's 6 channels)")
    print(f"{'decoder':30s} {'pads':>5s} {'pad-samples/s':>15s} {'× naive':>9s} {'≥1e6':>5s}")
    for name, pads, rate, ratio in bench_decoding(args.quick):
        ok = "yes" if rate >= TARGET else "no"
        print(f"{name:30s} {pads:5d} {rate:15.3e} {ratio:9.1f} {ok:>5s}")
    print("\ntouch decoding (TouchDecoder: k = 1 update_arrays, k > 1 update_batch)")
    print(
        f"{'scene':20s} {'pads':>5s} {'k':>4s} {'µs/frame':>10s} {'pad-samples/s':>15s} "
        f"{'core at 1 kHz':>14s}"
    )
    for scene, pads, k, us, rate in bench_touch(args.quick):
        print(f"{scene:20s} {pads:5d} {k:4d} {us:10.1f} {rate:15.3e} {us / 1000 * 100:13.1f}%")
    seconds = args.pty_seconds if args.pty_seconds is not None else (2.0 if args.quick else 10.0)
    r = bench_pty(seconds)
    print(
        f"\npty end to end at 1 kHz, 32 pads, board in its own process, {r['seconds']:.0f} s:"
        f"\n  frames received {r['received']}, lost {r['lost']} (decoder gaps {r['gaps']}, "
        f"crc errors {r['crc']}, board FIFO drops {r['dropped']})"
        f"\n  board write → SkinContact latency: median {r['median_ms']:.2f} ms, "
        f"p99 {r['p99_ms']:.2f} ms, max {r['max_ms']:.2f} ms over {r['n_lat']} frames"
    )
    print(f"\n(total {time.perf_counter() - t_start:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
