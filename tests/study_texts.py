"""Small study files for the command-line tests (few frequencies, so that a run is quick)."""

SYSTEMS = {
    # the paper's precision stage (Table II) with the 80 nm encoder
    "stage": """[plant]
num = [3.038e4]
den = [1.0, 0.7413, 243.3]
[controller]
type = "cglp_pid"
K = 16.41
wi = 94.25
wd = 529.2
wt = 1679.0
wr_alpha = 697.6
wr = 812.1
wf = 9420.0
gamma = 0.0
[sensor]
q = 80e-9
[simulation]
fs = 10000.0
""",
    # the paper's mass system (Table I), 9-bit sensor over 5000 um
    "mass": """[plant]
num = [1.0]
den = [1.0, 0.0, 0.0]
[controller]
type = "cglp_pid"
K = 6.0954e5
wi = 94.0
wd = 530.0
wt = 1680.0
wr_alpha = 160.0
wr = 172.0
wf = 9420.0
gamma = 0.5
[sensor]
full_scale = 5000e-6
bits = 9
[simulation]
fs = 10000.0
""",
}
AMPLITUDE = {"stage": "30e-6", "mass": "1e-3"}


def study(system="stage", freqs="[5.0, 50.0, 2]", tr_k="[0]", name="small"):
    """The TOML text of a study of one of the paper's systems."""
    return (f'name = "{name}"\n' + SYSTEMS[system] +
            f"[study]\namplitude = {AMPLITUDE[system]}\nfreqs_hz = {freqs}\ntr_k = {tr_k}\n")
