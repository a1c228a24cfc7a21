"""Hamner & Delp (2013) subject 19, trial run400, from ../shared (never copied in): its files,
and its cycle without the exo as the experiments use it."""
import warnings
from pathlib import Path

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "hamner2013" / "subject19"
IK, GRF, MODEL = DATA / "IK" / "run400_ik.mot", DATA / "ID" / "run400_grf.mot", DATA / "Models" / "final.osim"


def noexo_cycle(dt=0.001):
    """(subject, predicted GRF, joint torques) on the reported cycle, with the subject's --model."""
    from exojax.human.loads import human_loads
    from exojax.human.subject import cycle_part, prepare
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sub = prepare(IK, GRF, None, MODEL, dt=dt)
    grf, tau = cycle_part(sub, human_loads(sub))
    return (sub, grf, tau)
