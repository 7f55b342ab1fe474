r"""Join a running ``nhpbc launch`` as one agent, with zenoh and numpy only.

This program is the leader F of ``scenarios/valk2018_pendulums.yaml`` (a
point mass of 15 kg on a line, passive IDA-PBC with K_v = 15, pulled to
z* = 2 with gain 50, and joined to E by an edge of weight 30 that asks for
z_F - z_E = 0.5), written against the wire format of docs/distributed.md
and nothing of nhpbc. Start the team without F, then this program:

    nhpbc launch team.yaml --external F --ports 7447      # D on 7447, E on 7448
    python docs/examples/join_agent.py --scenario valk2018_pendulums \\
        --connect tcp/127.0.0.1:7447 --connect tcp/127.0.0.1:7448 \\
        --rate 100 --duration 1

In lockstep every agent waits, at control sample k, for its neighbours'
sample k; so does this one. A ROS 2 node behind a zenoh bridge, or a
program in any language, does the same with the same bytes.
"""

from __future__ import annotations

import argparse
import json
import queue
import time

import numpy as np
import zenoh

MASS, K_V = 15.0, 15.0  # point mass [kg], damping [N s/m]
EDGE_WEIGHT, EDGE_OFFSET = 30.0, 0.5  # edge E--F: z_F - z_E -> 0.5
LEADER_GAIN, TARGET = 50.0, 2.0  # leader term: z_F -> 2
Q0, V0 = -1.0, 0.0  # initial position [m] and velocity [m/s]


def encode(stamp: float, sequence: int, values: np.ndarray) -> bytes:
    """Send time, sequence number, values: little-endian float64 words."""
    return np.concatenate([[stamp, float(sequence)], values]).astype("<f8").tobytes()


def decode(payload: bytes) -> tuple[float, int, np.ndarray]:
    """(send time, sequence number, values) of one message."""
    words = np.frombuffer(payload, dtype="<f8")
    return float(words[0]), int(words[1]), words[2:].copy()


def main() -> None:
    """Run F in lockstep with its neighbour E, then print its final state as JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="valk2018_pendulums", help="the scenario's name")
    parser.add_argument("--name", default="F", help="this agent's name in the scenario")
    parser.add_argument("--neighbour", default="E", help="the agent whose z the law reads")
    parser.add_argument("--connect", action="append", required=True, help="endpoints of the team")
    parser.add_argument("--rate", type=float, default=100.0, help="control rate [Hz]")
    parser.add_argument("--duration", type=float, default=1.0, help="simulated time [s]")
    args = parser.parse_args()

    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("connect/endpoints", json.dumps(args.connect))
    config.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(config)
    inbox: queue.Queue[bytes] = queue.Queue()
    key = f"nhpbc/{args.scenario}/{args.neighbour}/z"
    subscriber = session.declare_subscriber(
        key, lambda sample: inbox.put(sample.payload.to_bytes())
    )
    publisher = session.declare_publisher(f"nhpbc/{args.scenario}/{args.name}/z")

    period = 1.0 / args.rate
    steps = int(round(args.duration * args.rate))
    q, v = Q0, V0
    held: dict[int, float] = {}  # the neighbour's z by sequence number
    sent: list[bytes] = []  # the last two samples, sent again while waiting
    trajectory = []
    for k in range(steps + 1):
        t = k * period
        z = q  # a point mass's cooperative variable is its position
        payload = encode(t, k, np.array([z]))
        publisher.put(payload)
        sent = [*sent[-1:], payload]
        resent = time.monotonic()
        while k not in held:  # lockstep: wait for the neighbour's sample k
            try:
                _, sequence, values = decode(inbox.get(timeout=0.025))
                if sequence >= k:
                    held[sequence] = float(values[0])  # values after z are for other terms
            except queue.Empty:
                pass
            if time.monotonic() - resent > 0.05:
                for again in sent:
                    publisher.put(again)
                resent = time.monotonic()
        z_neighbour = held.pop(k)
        u = EDGE_WEIGHT * (z_neighbour - z + EDGE_OFFSET) + LEADER_GAIN * (TARGET - z)
        tau = u - K_V * v  # passive IDA-PBC: M_d = M, V_d = 0, damping K_v
        trajectory.append((t, q, v, tau))
        if k == steps:
            break
        # Zero-order hold: τ is constant over the period, so this step is exact.
        q, v = q + v * period + 0.5 * tau / MASS * period**2, v + tau / MASS * period
    for again in sent:  # the neighbour may still be waiting for the last sample
        publisher.put(again)
    time.sleep(0.1)
    subscriber.undeclare()
    session.close()
    print(json.dumps({"agent": args.name, "trajectory": trajectory}))


if __name__ == "__main__":
    main()
