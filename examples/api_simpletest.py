# SPDX-License-Identifier: MIT
"""softhand Python API, simplest test: a simulated hand grasps a rigid object, streams and records
telemetry, releases. Runs as it is (no hardware): ``python examples/api_simpletest.py [OUT.mcap]``.
With a real board, replace ``softhand.Hand.sim(...)`` by ``softhand.Hand("/dev/ttyACM0")``.
"""

import sys

import softhand

out = sys.argv[1] if len(sys.argv) > 1 else "api_simpletest.mcap"

with softhand.Hand.sim(object="rigid") as hand:
    st = hand.status()
    print(
        "board %s, firmware %s, state %s, calibration %s"
        % (st["board"], st["firmware"], st["state"], "valid" if st["calibration"]["valid"] else "none")
    )
    print("params: kp =", hand.get("kp"))

    outcome = hand.grasp(forces_n=[0.5, 0.5, 1.0], wait=True, wait_timeout=30)
    print("grasp outcome:", outcome)

    for rec in hand.records(count=20):  # 100 Hz telemetry, decoded
        last = rec
    print(
        "record %d: contact forces %s N, duty %s %%"
        % (
            last["seq"],
            [f["fc_mN"] / 1000.0 for f in last["fingers"]],
            [round(f["duty_u16"] * 100.0 / 65535, 1) for f in last["fingers"]],
        )
    )

    rec_stats = hand.record(out, duration=1.0)  # .mcap: ROS 2 messages; .csv: the CSV format
    print("recorded %d records to %s (%d gaps)" % (rec_stats["rows_in_file"], out, rec_stats["gaps"]))

    hand.release(wait=True)
    print("released; state", hand.status()["state"])
