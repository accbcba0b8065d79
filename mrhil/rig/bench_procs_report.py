"""The figures of ``mrhil bench loop --processes`` drawn from its own rows (rig/bench_procs.py):
issue 13's goals as ratios to the same run's floors, the player's own silences, each deadline
miss's cause (:func:`attribute_misses`), and the /proc readings (CPU time, socket drops)."""

from __future__ import annotations

import os
from pathlib import Path


def socket_drops(pid: int | None = None, fd: int | None = None) -> int:
    """Datagrams dropped at the UDP sockets of process ``pid`` (or at the socket ``fd`` of this
    process) for a full receive buffer: /proc/net/udp's ``drops`` column for their inodes."""
    inodes = set()
    if fd is not None:
        inodes.add(str(os.fstat(fd).st_ino))
    for link_path in Path(f"/proc/{pid}/fd").iterdir() if pid is not None else ():
        try:
            link = os.readlink(link_path)
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    total = 0
    for line in Path("/proc/self/net/udp").read_text().splitlines()[1:]:
        f = line.split()
        if len(f) > 12 and f[9] in inodes:
            total += int(f[-1])
    return total


def proc_cpu_ns(pid: int) -> int:
    """CPU time of process ``pid``, all threads, in ns (/proc/PID/task/*/schedstat)."""
    total = 0
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            total += int((task / "schedstat").read_text().split()[0])
        except (OSError, ValueError, IndexError):
            pass
    return total


def sensor_gaps(sent: list, timeout_s: float) -> int:
    """Silences longer than the E2E timeout between one corner's sensor frames at the collector
    (``sent``: (time, id, counter) rows): the rig's player stalled, so a SENSOR_TIMEOUT of the
    service then is the rig's, not the service's."""
    last: dict[int, float] = {}
    gaps = 0
    for ts, cid, _ in sorted(sent):
        if cid in last and ts - last[cid] > timeout_s:
            gaps += 1
        last[cid] = ts
    return gaps


def goals(res: dict) -> dict:
    """Issue 13's goals against this run's own floors (ratios, never absolute times alone)."""
    out: dict = {}
    late = res["floor_sleep"]["clock_nanosleep_rt"]
    sleep_rate = late["late_over_1_period"] / max(late["n"], 1)
    for key in ("1_corner", "4_corner"):
        echo = res[f"floor_echo_{key}"]
        for engine in ("python", "c"):
            svc = res[f"service_{key}_{engine}"]
            p99, e99 = svc["latency_us"]["p99"], echo["latency_us"]["p99"]
            rate = svc["deadline_misses"] / max(svc["sensor_frames_sent"], 1)
            g = {"latency_p99_over_echo_p99": round(p99 / e99, 2) if p99 and e99 else None,
                 "deadline_miss_rate": round(rate, 5),
                 "sleep_floor_late_rate": round(sleep_rate, 5),
                 "misses_not_above_sleep_floor": rate <= sleep_rate}
            if key == "4_corner":
                g["cpu_under_goal"] = svc["cpu_share_of_core"] < (0.10 if engine == "python"
                                                                   else 0.06)
            if engine == "python":
                g["handler_p50_under_15us"] = (svc["handler_us"]["p50"] or 1e9) <= 15.0
            out[f"{key}_{engine}"] = g
    return out


MISS_CAUSES = ("player_late", "transport_in", "player_spacing", "service_no_command", "service",
               "transport")


def attribute_misses(sensor_rows: list, commands: list, player: list, service: list,
                     period_s: float, early_periods: float = 0.75) -> dict:
    """Every deadline miss of one run given one cause, in this order (counts add up to the
    misses; bench_rt._pair's rule for what a miss is):

    * ``player_late``: the player sent that sensor frame more than half a period after its
      deadline, or skipped the period before it (the rig's clock, not the service's);
    * ``transport_in``: the service never received it (no receive record in its process);
    * ``player_spacing``: the service received it less than ``early_periods`` (the
      second-sender guard's 3/4, service/guards.py) after that corner's previous frame and, by
      design, did not use it: the player's previous frame was more than half a period late
      (the guard keeps the slot of a frame up to half a period late: the rig's timing);
    * ``service_no_command``: the service received it and sent no command for it otherwise;
    * ``service`` / ``transport``: the command came: the service's own receive-to-send time
      (the frame's kernel receive stamp at its socket to the return of its send) against the
      rest of the latency (both transport legs; the command never seen at the collector counts
      as transport), whichever is larger.

    ``sensor_rows``: (collector stamp, corner, counter) of each sensor frame; ``commands``:
    (collector stamp, corner, echo counter), both in the collector's order; ``player``: (wall
    time before send, corner, counter, lateness ns, after a skip); ``service``: (corner,
    counter, receive stamp, time its answer's send began or 0). All times wall-clock seconds
    of this machine."""
    import bisect
    sent_at: dict[tuple[int, int], list[float]] = {}
    for ts, corner, counter in sensor_rows:
        sent_at.setdefault((corner, counter), []).append(ts)
    misses: list[tuple[int, int, float, float | None]] = []      # corner, counter, t, t_cmd
    for ts, corner, echo in commands:
        times = sent_at.get((corner, echo))
        while times and times[0] <= ts:
            t = times.pop(0)
            if times and times[0] <= ts:
                misses.append((corner, echo, t, None))
                continue
            if ts - t > period_s:
                misses.append((corner, echo, t, ts))
            break
    misses += [(k[0], k[1], t, None) for k, v in sent_at.items() for t in v]

    def index(rows, key_of, time_of):
        out: dict = {}
        for r in sorted(rows, key=time_of):
            out.setdefault(key_of(r), ([], []))
            out[key_of(r)][0].append(time_of(r))
            out[key_of(r)][1].append(r)
        return out
    pl = index(player, lambda r: (r[1], r[2]), lambda r: r[0])
    sv = index(service, lambda r: (r[0], r[1]), lambda r: r[2])
    window = 8 * period_s                # the counter repeats every 16 periods
    counts = dict.fromkeys(MISS_CAUSES, 0)
    t_first = min((r[0] for r in sensor_rows), default=0.0)
    when: dict[str, list[float]] = {c: [] for c in MISS_CAUSES}
    service_us: list[float] = []

    def nearest(table, key, t, before):
        times, rows = table.get(key, ([], []))
        i = bisect.bisect_right(times, t)
        cand = [j for j in ((i - 1,) if before else (i - 1, i)) if 0 <= j < len(times)]
        cand = [j for j in cand if abs(times[j] - t) <= window]
        return rows[min(cand, key=lambda j: abs(times[j] - t))] if cand else None

    prev_rx: dict[tuple[int, float], float] = {}      # (corner, rx) -> that corner's previous rx
    for corner in {r[0] for r in service}:
        rx = sorted(r[2] for r in service if r[0] == corner)
        prev_rx.update({(corner, b): a for a, b in zip(rx, rx[1:])})
    for corner, counter, t, t_cmd in misses:
        p = nearest(pl, (corner, counter), t, before=True)
        s = nearest(sv, (corner, counter), t, before=False)
        if p is not None and (p[3] > period_s * 5e8 or p[4]):
            cause = "player_late"
        elif s is None:
            cause = "transport_in"
        elif not s[3] and s[2] - prev_rx.get((corner, s[2]), -1.0) < early_periods * period_s:
            cause = "player_spacing"
        elif not s[3]:
            cause = "service_no_command"
        else:
            own = s[3] - s[2]
            service_us.append(own * 1e6)
            rest = (t_cmd - t - own) if t_cmd is not None else float("inf")
            cause = "service" if own >= rest else "transport"
        counts[cause] += 1
        if len(when[cause]) < 20:
            when[cause].append(round(t - t_first, 4))
    from mrhil.service.stats import summarise
    return {"misses": len(misses), **counts,
            "service_receive_to_send_us_of_misses": summarise(service_us),
            "first_20_t_s_by_cause": {c: v for c, v in when.items() if v}}


def attribution(codec, corners, rows, player, answers, period) -> dict:
    """The misses by cause (bench_procs_report.attribute_misses) and the service's own
    receive-to-send time over every answered frame."""
    from mrhil.service.stats import summarise
    from mrhil.wire.crc import p02_counter
    from mrhil.wire.messages import CurrentCommand, SensorFrame
    sensor = {codec.frame_id(SensorFrame, c): c for c in corners}
    command = {codec.frame_id(CurrentCommand, c): c for c in corners}
    s_rows = [(ts, sensor[cid], p02_counter(d)) for ts, cid, d in rows if cid in sensor]
    c_rows = []
    for ts, cid, d in rows:
        msg = getattr(codec.decode(cid, d), "message", None) if cid in command else None
        if msg is not None:
            c_rows.append((ts, command[cid], msg.echo_counter))
    pl = [(w, sensor[cid], q, late, after) for w, cid, q, late, after in player]
    sv = [(sensor[int(cid)], int(q), rx, tx) for cid, q, rx, tx in answers if int(cid) in sensor]
    own = [(tx - rx) * 1e6 for _, _, rx, tx in sv if tx]
    return {"service_receive_to_send_us": summarise(own),
            "miss_causes": attribute_misses(s_rows, c_rows, pl, sv, period)}

