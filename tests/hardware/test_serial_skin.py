"""``safetouch drive --skin PORT``: a real board's frames in place of the shadow's board —
here the simulated board's firmware on a pseudo-terminal stands in for the cable."""

from __future__ import annotations

import time

import safetouch
from safetouch.sim.drive import SerialSkin
from safetouch.skin.board import SimulatedBoard, demo_script
from safetouch.skin.pad_model import PadFault
from safetouch.skin.simulated_skin import SimulatedSkin


def test_serial_skin_turns_board_frames_into_cuff_contacts() -> None:
    panda = safetouch.load_robot("panda")
    pads = sum(c.pad_count for c in panda.description.cuffs)
    board = SimulatedBoard(SimulatedSkin(pads), demo_script(pads, idle=0.7, peak=12.0)).start()
    try:
        skin = SerialSkin(panda, board.port_name)
        try:
            contacts = []
            deadline = time.monotonic() + 20.0
            while not contacts and time.monotonic() < deadline:
                time.sleep(0.02)
                contacts, faults = skin.read()
            skin.sense(None)  # type: ignore[arg-type]  # nothing to simulate
        finally:
            skin.close()
    finally:
        board.stop()
    assert contacts, "no contact from the board within 20 s"
    assert {c.cuff for c in contacts} <= {c.name for c in panda.description.cuffs}
    assert all(c.force > 0.0 for c in contacts) and faults == ()


def test_serial_skin_reports_the_boards_pad_faults() -> None:
    """A pad with an open electrode on the real board is a fault the controller sees
    (it stops the arm), as the simulated board's faults are."""
    panda = safetouch.load_robot("panda")
    pads = sum(c.pad_count for c in panda.description.cuffs)
    pad_model = SimulatedSkin(pads)
    pad_model.inject_fault(3, PadFault("open", layer="x"))
    board = SimulatedBoard(pad_model, demo_script(pads, idle=0.7, peak=12.0)).start()
    try:
        skin = SerialSkin(panda, board.port_name)
        try:
            faults: tuple[str, ...] = ()
            deadline = time.monotonic() + 20.0
            while not faults and time.monotonic() < deadline:
                time.sleep(0.02)
                _, faults = skin.read()
        finally:
            skin.close()
    finally:
        board.stop()
    assert faults and faults[0].startswith("pad 3: "), faults
