"""The C of the secured frames: AES-128-CMAC against RFC 4493 and `cryptography`, signing
against mrhil.wire.frameauth, and the damper node (mrhil_node.c) against the Python node:
forged 4.095 A commands are clamped (plain) or rejected (authenticated), missing ones fall back."""

from __future__ import annotations

import random
import shutil
import subprocess

import pytest
from cryptography.hazmat.primitives.ciphers import algorithms
from cryptography.hazmat.primitives.cmac import CMAC

import firmware_protocol
from mrhil.rig.nodes import DamperNode, NodeLimits
from mrhil.service.config import load_hil
from mrhil.wire.codec import Codec
from mrhil.wire.e2e import Channel, E2EConfig, Sender
from mrhil.wire.frameauth import AuthLayout, FrameSigner, FrameVerifier, FreshnessState
from mrhil.wire.messages import ControllerMode, CurrentCommand, SensorFrame
from tests.conftest import CONFIGS

CC = shutil.which("gcc") or shutil.which("cc")
CFLAGS = ["-std=c99", "-O1", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]
pytestmark = pytest.mark.skipif(CC is None, reason="no C compiler")

HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "mrhil.h"
#include "mrhil_e2e.h"
#include "mrhil_e2e_ids.h"
#include "mrhil_secoc.h"
#include "mrhil_node.h"

static int hexval(char c) { return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ?
    c - 'a' + 10 : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1; }
static int hex_in(const char *s, uint8_t *d) { int n = 0;   /* stops at the first non-hex */
    while (hexval(s[2 * n]) >= 0 && hexval(s[2 * n + 1]) >= 0) {
        d[n] = (uint8_t)(hexval(s[2 * n]) * 16 + hexval(s[2 * n + 1])); n++; } return n; }
static void hex_out(const uint8_t *d, int n) { for (int i = 0; i < n; i++) printf("%02x", d[i]); }

int main(void) {
    static char line[8192]; static uint8_t key[16], buf[4096]; mrhil_cmac_key_t ck;
    static mrhil_damper_node_t node;
    while (fgets(line, sizeof line, stdin)) {
        char *p = line + 2;
        if (line[0] == 'C') {            /* C keyhex msghex|- : full CMAC */
            hex_in(p, key); mrhil_cmac_init(&ck, key);
            int n = p[33] == '-' ? 0 : hex_in(p + 33, buf);
            uint8_t mac[16]; mrhil_cmac(&ck, buf, (size_t)n, mac); hex_out(mac, 16); printf("\n");
        } else if (line[0] == 'S') {     /* S keyhex fv framehex : sign SensorAuth_FL */
            unsigned long long fv; int used;
            hex_in(p, key); mrhil_cmac_init(&ck, key);
            sscanf(p + 33, "%llu %n", &fv, &used);
            int n = hex_in(p + 33 + used, buf);
            const mrhil_secoc_layout_t lay = MRHIL_SENSOR_AUTH_FL_AUTH_LAYOUT;
            static const uint8_t ids[16] = MRHIL_SENSOR_AUTH_FL_E2E_DATA_ID_LIST;
            mrhil_secoc_sign(&ck, &lay, MRHIL_SENSOR_AUTH_FL_E2E_DATA_ID, buf, (size_t)n, fv);
            mrhil_e2e_p02_protect(buf, (size_t)n, ids, (uint8_t)(buf[1] & 0x0F));
            hex_out(buf, n); printf("\n");
        } else if (line[0] == 'N') {     /* N auth keyhex imax failsafe */
            int auth; double imax, fs; char khex[40];
            sscanf(p, "%d %32s %lf %lf", &auth, khex, &imax, &fs); hex_in(khex, key);
            mrhil_damper_node_config_t c; memset(&c, 0, sizeof c);
            c.current_max_a = imax; c.fail_safe_a = fs; c.timeout_periods = 5;
            c.auth_hold_periods = 200; c.auth = auth != 0;
            c.backoff_after = 255; c.backoff_periods = 100; c.backoff_max_periods = 10000;
            mrhil_secoc_layout_t lay = MRHIL_COMMAND_AUTH_FL_AUTH_LAYOUT; c.layout = lay;
            memcpy(c.key, key, 16);
            static const uint8_t ids_a[16] = MRHIL_COMMAND_AUTH_FL_E2E_DATA_ID_LIST;
            static const uint8_t ids_p[16] = MRHIL_COMMAND_FL_E2E_DATA_ID_LIST;
            c.data_id = MRHIL_COMMAND_AUTH_FL_E2E_DATA_ID;
            c.frame_length = auth ? MRHIL_COMMAND_AUTH_FL_LENGTH : MRHIL_COMMAND_FL_LENGTH;
            memcpy(c.e2e.p02.data_id_list, auth ? ids_a : ids_p, 16);
            c.e2e.p02.data_length = c.frame_length;
            c.e2e.p02.max_delta_counter_init = 1; c.e2e.p02.max_no_new_or_repeated_data = 4;
            c.e2e.p02.sync_counter_init = 0;
            c.e2e.sm.window_size_valid = 5; c.e2e.sm.window_size_init = 5; c.e2e.sm.window_size_invalid = 5;
            c.e2e.sm.min_ok_state_init = 5; c.e2e.sm.max_error_state_init = 0;
            c.e2e.sm.min_ok_state_valid = 3; c.e2e.sm.max_error_state_valid = 2;
            c.e2e.sm.min_ok_state_invalid = 5; c.e2e.sm.max_error_state_invalid = 0;
            c.e2e.period_us = 1000; c.e2e.timeout_us = 5000; c.e2e.profile_behavior = true;
            printf("%d\n", (int)mrhil_damper_node_init(&node, &c, 0));
        } else if (line[0] == 'F') {     /* F now_us framehex : feed, one period, current */
            unsigned long now; int used;
            sscanf(p, "%lu %n", &now, &used);
            int n = hex_in(p + used, buf);
            int v = (int)mrhil_damper_node_feed(&node, buf, (size_t)n, (uint32_t)now);
            mrhil_damper_node_period(&node);
            printf("%d %.6f\n", v, mrhil_damper_node_current(&node));
        } else if (line[0] == 'P') {     /* P : a period without a frame */
            mrhil_damper_node_period(&node);
            printf("%.6f\n", mrhil_damper_node_current(&node));
        }
        fflush(stdout);
    }
    return 0;
}
"""


@pytest.fixture(scope="module")
def harness(tmp_path_factory):
    d = tmp_path_factory.mktemp("secoc_c")
    src = d / "harness.c"
    src.write_text(HARNESS)
    fp = firmware_protocol.PACKAGE_DIR
    exe = d / "harness"
    subprocess.run([CC, *CFLAGS, "-Wno-unused-function", "-I", str(fp), str(src),
                    str(fp / "mrhil.c"), str(fp / "mrhil_e2e.c"), str(fp / "mrhil_secoc.c"),
                    str(fp / "mrhil_node.c"), "-lm", "-o", str(exe)], check=True)

    def run(lines):
        out = subprocess.run([str(exe)], input="\n".join(lines) + "\n", capture_output=True,
                             text=True, check=True, timeout=60)
        return out.stdout.split("\n")[:-1]
    return run


# RFC 4493 section 4: AES-128 key and the four examples
RFC_KEY = "2b7e151628aed2a6abf7158809cf4f3c"
RFC_MSG = ("6bc1bee22e409f96e93d7e117393172aae2d8a571e03ac9c9eb76fac45af8e51"
           "30c81c46a35ce411e5fbc1191a0a52eff69f2445df4f9b17ad2b417be66c3710")
RFC = [(0, "bb1d6929e95937287fa37d129b756746"), (16, "070a16b46b4d4144f79bdd9dd04a287c"),
       (40, "dfa66747de9ae63030ca32611497c827"), (64, "51f0bebf7e3b9d92fc49741779363cfe")]


def test_cmac_matches_the_rfc_4493_examples(harness):
    out = harness([f"C {RFC_KEY} {RFC_MSG[:2 * n] or '-'}" for n, _ in RFC])
    assert out == [mac for _, mac in RFC]


def test_cmac_matches_cryptography_on_random_vectors(harness):
    rng = random.Random(11)
    cases = []
    for _ in range(400):
        key = rng.randbytes(16)
        msg = rng.randbytes(rng.choice([0, 1, 15, 16, 17, 31, 32, 33, rng.randrange(0, 90)]))
        c = CMAC(algorithms.AES(key))
        c.update(msg)
        cases.append((f"C {key.hex()} {msg.hex() or '-'}", c.finalize().hex()))
    assert harness([c for c, _ in cases]) == [m for _, m in cases]


def test_the_c_sensor_node_signs_as_python_does(harness):
    codec = Codec("fd", auth=True)
    spec = codec.spec_for(SensorFrame, 0)
    rng = random.Random(5)
    tx = Sender(codec)
    lines, want = [], []
    for k in range(100):
        key = rng.randbytes(16)
        fv = rng.choice([1, k + 1, 2 ** 32 - 1, 2 ** 32, 2 ** 40 + k, 2 ** 63 + k])
        f = tx.encode(SensorFrame(0, rng.uniform(-60, 60), rng.uniform(-500, 500),
                                  rng.uniform(-0.3, 0.3), rng.uniform(0, 4)))
        lines.append(f"S {key.hex()} {fv} {f.data.hex()}")
        want.append(AuthLayout(spec, key).sign(f.data, fv).hex())
    assert harness(lines) == want


def _nodes(auth):
    hil = load_hil(CONFIGS / "hil_virtual.yaml")
    key = bytes(range(16))
    codec = Codec("fd", auth=auth)
    spec = codec.spec_for(CurrentCommand, 0)
    lim = NodeLimits(hil.system.damper.current_max_a, hil.controller.fail_safe_current_a)
    ver = FrameVerifier(codec, {"DamperFL": key}, [spec.name], FreshnessState(None)) if auth else None
    py = DamperNode(codec, 0, lim, Channel(spec, E2EConfig(), 0.001), ver)
    signer = FrameSigner(codec, {"DamperFL": key}, [spec.name], FreshnessState(None))
    return codec, key, lim, py, signer


def node_script(frames, py, auth, key, lim):
    """The C harness's script for ``frames`` (one per 1 ms period) and what the Python node
    ``py`` holds after each: (lines, currents rounded to 1 uA)."""
    lines = [f"N {int(auth)} {key.hex()} {lim.current_max_a} {lim.fail_safe_a}"]
    want = []
    for k, f in enumerate(frames):
        lines.append(f"F {k * 1000} {f.data.hex()}")
        py.feed(f.data, k * 1e-3)
        py.period()
        want.append(round(py.current_a, 6))
    return lines, want


@pytest.mark.parametrize("auth", [False, True])
def test_the_c_damper_node_equals_the_python_node_on_genuine_forged_and_missing(harness, auth):
    codec, key, lim, py, signer = _nodes(auth)
    tx, forger = Sender(codec), Sender(codec)
    rng = random.Random(2)
    frames = []
    for k in range(300):                  # genuine, some above I_max (the node clamps)
        f = tx.encode(CurrentCommand(0, round(rng.uniform(0, 2.0), 3), ControllerMode.FSMC, k % 16))
        frames.append(signer.sign(f) if auth else f)
    recorded = frames[100]
    for k in range(300, 600):             # a forger: 4.095 A, CRC right, counter +1, no key
        f = forger.encode(CurrentCommand(0, 4.095, ControllerMode.FSMC, k % 16))
        frames.append(f if not auth else f._replace(data=f.data))
    frames.append(recorded)               # a replay
    lines, want = node_script(frames, py, auth, key, lim)
    lines += ["P"] * 10                   # the commands stop
    out = harness(lines)
    assert out[0] == "1"
    got = [float(x.split()[1]) for x in out[1:1 + len(frames)]]
    assert got == pytest.approx(want, abs=1e-9)
    assert max(got) <= lim.current_max_a                        # never above the node's I_max
    forged = got[300 + 10:600]
    if auth:                                                    # rejected: fail-safe throughout
        assert set(forged) == {lim.fail_safe_a}
        assert {x.split()[0] for x in out[1 + 300:1 + 600]} <= {"3", "5"}   # BAD_MAC, BACKOFF
    else:                    # no key needed: taken once E2E re-validates, but clamped to I_max
        assert set(forged) <= {lim.fail_safe_a, lim.current_max_a}
        assert forged.count(lim.current_max_a) > 250
    assert [float(x) for x in out[-3:]] == [lim.fail_safe_a] * 3           # missing -> fail-safe
