"""read_osim on the Hamner 2013 subject 19 model, and on bad files."""
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from exojax.errors import InputError
from exojax.io.osim import read_osim

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "hamner2013" / "subject19"
MODEL = DATA / "Models" / "final.osim"


@pytest.fixture(scope="module")
def model():
    if not MODEL.is_file():
        pytest.skip(f"shared model not found: {MODEL}")
    return read_osim(MODEL)


@pytest.mark.shared
def test_counts_and_mass(model):
    assert model.total_mass == pytest.approx(66.24, abs=0.01)
    assert len(model.bodies) == 20
    assert len(model.joints) == 20
    assert len(model.coordinates) == 37
    pelvis = model.bodies["pelvis"]
    assert pelvis.com.shape == (3,) and pelvis.inertia.shape == (6,)
    assert model.coordinates["knee_angle_r"].joint == "knee_r"
    joint, rng, default = model.coordinates["knee_angle_r"]
    assert rng == pytest.approx([-2.7925268, 0.17453293]) and default == 0.0


@pytest.mark.shared
def test_knee_offsets(model):
    knee = model.joints["knee_r"]
    assert (knee.type, knee.parent, knee.child) == ("CustomJoint", "femur_r", "tibia_r")
    assert knee.parent_offset.translation == pytest.approx([-0.00479, -0.41912, 0.0], abs=1e-5)
    assert knee.child_offset.translation == pytest.approx([0, 0, 0])
    assert knee.coordinates == ["knee_angle_r"]
    ground = model.joints["ground_pelvis"]
    assert ground.parent == "ground" and len(ground.coordinates) == 6
    ankle = model.joints["ankle_r"]
    assert ankle.parent == "tibia_r"
    assert np.linalg.norm(ankle.parent_offset.translation) == pytest.approx(0.458, abs=1e-3)


@pytest.mark.shared
def test_knee_translation_spline(model):
    knee = model.joints["knee_r"]
    # spline knots and scale straight from the XML
    root = ET.parse(MODEL).getroot()
    ax = root.find(".//CustomJoint[@name='knee_r']/SpatialTransform/TransformAxis[@name='translation1']")
    x = np.array(ax.findtext(".//SimmSpline/x").split(), float)
    y = np.array(ax.findtext(".//SimmSpline/y").split(), float)
    scale = float(ax.findtext("MultiplierFunction/scale"))
    # through every knot
    t1 = np.array([knee.translation(q)[0] for q in x])
    assert t1 == pytest.approx(scale * y, abs=1e-12)
    # at q=0 between the bracketing knots -0.1745 and 0.1973, and tiny
    i = np.searchsorted(x, 0.0)
    lo, hi = sorted(scale * y[i - 1:i + 1])
    t0 = knee.translation(0.0)
    assert lo <= t0[0] <= hi and abs(t0[0]) < 1e-5
    assert t0[2] == 0.0
    # array input gives one row per value; defaults used when q is None
    assert knee.translation(np.array([-1.0, 0.0])).shape == (2, 3)
    assert knee.translation() == pytest.approx(t0)
    assert [a for a, _ in knee.rotations(-0.5)][0] == pytest.approx([0, 0, 1])
    assert knee.rotations(-0.5)[0][1] == pytest.approx(-0.5)


def _write(path, text):
    path.write_text(text)
    return path


V4 = """<?xml version="1.0"?>
<OpenSimDocument Version="40000"><Model name="m">
 <BodySet><objects>
  <Body name="thigh"><mass>2</mass><mass_center>0 -0.2 0</mass_center><inertia>1 2 3 0 0 0</inertia></Body>
  <Body name="shank"><mass>1.5</mass></Body>
 </objects></BodySet>
 <JointSet><objects>
  <PinJoint name="hip"><socket_parent_frame>/ground</socket_parent_frame>
   <socket_child_frame>/bodyset/thigh</socket_child_frame>
   <coordinates><Coordinate name="hip_q"><default_value>0.1</default_value><range>-1 1</range></Coordinate></coordinates>
  </PinJoint>
  <CustomJoint name="knee"><socket_parent_frame>thigh_offset</socket_parent_frame>
   <socket_child_frame>shank</socket_child_frame>
   <coordinates><Coordinate name="knee_q"><range>-2 0</range></Coordinate></coordinates>
   <frames><PhysicalOffsetFrame name="thigh_offset"><socket_parent>/bodyset/thigh</socket_parent>
    <translation>0 -0.4 0</translation><orientation>0 0 0.5</orientation></PhysicalOffsetFrame></frames>
   <SpatialTransform>
    <TransformAxis name="rotation1"><coordinates>knee_q</coordinates><axis>0 0 1</axis>
     <LinearFunction name="function"><coefficients>1 0</coefficients></LinearFunction></TransformAxis>
    <TransformAxis name="translation1"><coordinates>knee_q</coordinates><axis>1 0 0</axis>
     <PolynomialFunction name="function"><coefficients>2 0 1</coefficients></PolynomialFunction></TransformAxis>
    <TransformAxis name="translation2"><coordinates>knee_q</coordinates><axis>0 1 0</axis>
     <MultiplierFunction name="function"><function><NaturalCubicSpline name="f"><x>-2 -1 0</x><y>0 1 4</y>
     </NaturalCubicSpline></function><scale>2</scale></MultiplierFunction></TransformAxis>
    <TransformAxis name="translation3"><coordinates/><axis>0 0 1</axis>
     <Constant name="function"><value>0.25</value></Constant></TransformAxis>
   </SpatialTransform>
  </CustomJoint>
 </objects></JointSet>
</Model></OpenSimDocument>"""


def test_small_v4_model(tmp_path):
    m = read_osim(_write(tmp_path / "m.osim", V4))
    assert m.total_mass == pytest.approx(3.5)
    hip, knee = m.joints["hip"], m.joints["knee"]
    assert (hip.type, hip.parent, hip.child) == ("PinJoint", "ground", "thigh")
    assert hip.parent_offset.translation == pytest.approx([0, 0, 0])
    assert m.coordinates["hip_q"].default == 0.1
    assert (knee.parent, knee.child) == ("thigh", "shank")
    assert knee.parent_offset.translation == pytest.approx([0, -0.4, 0])
    assert knee.parent_offset.orientation == pytest.approx([0, 0, 0.5])
    # x: 2q^2 + 1, y: 2*spline (through knots), z: constant
    assert knee.translation(-1.0) == pytest.approx([3.0, 2.0, 0.25])
    assert knee.translation({"knee_q": 0.0}) == pytest.approx([1.0, 8.0, 0.25])
    # beyond the last knot: linear with the end slope
    spline = knee.transform[2].function.function
    slope = spline._slopes[1]
    assert knee.translation(0.5)[1] == pytest.approx(2 * (4 + 0.5 * slope))


V3 = """<?xml version="1.0"?>
<OpenSimDocument Version="30000"><Model name="m3"><BodySet><objects>
 <Body name="ground"><mass>0</mass></Body>
 <Body name="thigh"><mass>2</mass><mass_center>0 -0.2 0</mass_center>
  <inertia_xx>1</inertia_xx><inertia_yy>2</inertia_yy><inertia_zz>3</inertia_zz>
  <Joint><CustomJoint name="hip"><parent_body>ground</parent_body>
   <location_in_parent>0.1 0.9 0</location_in_parent><orientation_in_parent>0 0 0</orientation_in_parent>
   <location>0 0 0</location><orientation>0 0 0</orientation>
   <CoordinateSet><objects><Coordinate name="hip_q"><default_value>0</default_value><range>-1 1</range></Coordinate></objects></CoordinateSet>
   <SpatialTransform><TransformAxis name="rotation1"><function><LinearFunction><coefficients>1 0</coefficients></LinearFunction></function>
    <coordinates>hip_q</coordinates><axis>0 0 1</axis></TransformAxis></SpatialTransform>
  </CustomJoint></Joint></Body>
</objects></BodySet></Model></OpenSimDocument>"""


def test_small_v3_model(tmp_path):
    m = read_osim(_write(tmp_path / "m3.osim", V3))
    assert list(m.bodies) == ["thigh"]
    assert m.bodies["thigh"].inertia == pytest.approx([1, 2, 3, 0, 0, 0])
    hip = m.joints["hip"]
    assert (hip.parent, hip.child) == ("ground", "thigh")
    assert hip.parent_offset.translation == pytest.approx([0.1, 0.9, 0])
    assert hip.coordinates == ["hip_q"] and m.coordinates["hip_q"].joint == "hip"
    assert hip.rotations(0.3)[0][1] == pytest.approx(0.3)


@pytest.mark.parametrize("text, problem", [
    ("this is not xml", "not valid XML"),
    (V4[: len(V4) // 2], "not valid XML"),
    ("<OpenSimDocument><Model name='m'><JointSet><objects/></JointSet></Model></OpenSimDocument>", "no BodySet"),
    ("<OpenSimDocument><Model name='m'><BodySet><objects><Body name='a'><mass>1</mass></Body></objects></BodySet>"
     "</Model></OpenSimDocument>", "no JointSet"),
    ("<OpenSimDocument><Model name='m'><BodySet><objects><Body name='a'/></objects></BodySet>"
     "<JointSet><objects/></JointSet></Model></OpenSimDocument>", "body a has no <mass>"),
    (V4.replace("<mass>2</mass>", "<mass>heavy</mass>"), "not numeric"),
    (V4.replace("thigh_offset</socket_parent_frame>", "nowhere</socket_parent_frame>"), "cannot resolve frame"),
])
def test_bad_files(tmp_path, text, problem):
    path = _write(tmp_path / "bad.osim", text)
    with pytest.raises(InputError) as err:
        read_osim(path)
    assert str(err.value).startswith(f"{path}: ") and problem in str(err.value)
    assert "\n" not in str(err.value)


def test_missing_file(tmp_path):
    path = tmp_path / "absent.osim"
    with pytest.raises(InputError, match="file not found") as err:
        read_osim(path)
    assert str(path) in str(err.value)
