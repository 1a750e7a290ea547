"""Identity signatures (omnitrack.track.identity) and their use by the polar tracker: colour / intensity histograms
of polar boxes, the Hellinger distance, and people who meet and turn back keeping their ids."""

import math

import numpy as np
import pytest

from omnitrack.config.track import TrackConfig
from omnitrack.errors import ConfigError
from omnitrack.track.identity import (DetectionSignatures, FrameSignatures, colour_bin_image, hellinger,
                                      mean_signature)
from omnitrack.track.tracker import track_sequence

from .test_tracker import CENTRE, ids_of_person, make_dets

SIZE = (1000, 1000)


_YS, _XS = np.mgrid[0:SIZE[1], 0:SIZE[0]]
_RR = np.hypot(_XS - CENTRE[0], _YS - CENTRE[1])
_TH = np.arctan2(_YS - CENTRE[1], _XS - CENTRE[0])


def _paint(img, theta, r, colour, half_w=20.0, half_l=40.0):
    """Fill the polar box around (theta, r) (tangential half-width half_w px, radial half-length half_l px)."""
    y0, y1 = int(max(0, CENTRE[1] - r - half_l - 2)), int(min(SIZE[1], CENTRE[1] + r + half_l + 3))
    band = slice(y0, y1)
    d = np.abs((_TH[band] - theta + math.pi) % (2 * math.pi) - math.pi)
    m = (np.abs(_RR[band] - r) <= half_l) & (d <= math.asin(half_w / r))
    img[band][m] = colour


def _box(theta, r):
    return np.array([[theta % (2 * math.pi), 2 * math.asin(20.0 / r), r - 40.0, r + 40.0]])


def test_colour_bins_hue_and_gray():
    img = np.zeros((4, 3, 3), np.uint8)
    img[0] = (0, 0, 255)      # saturated red (BGR)
    img[1] = (255, 0, 0)      # saturated blue
    img[2] = (128, 128, 128)  # gray: a value bin
    img[3] = (10, 10, 10)     # dark: a value bin, whatever its hue
    img[3, 0] = (0, 0, 20)    # too dark for its hue to count
    b, nb = colour_bin_image(img)
    assert nb == 8 * 3 + 8
    assert len(set(b[0])) == 1 and len(set(b[1])) == 1 and b[0, 0] != b[1, 0]
    assert b[0, 0] < 24 and b[1, 0] < 24            # chromatic bins
    assert b[2, 0] == 24 + 128 * 8 // 256            # value bins after the chromatic ones
    assert b[3, 0] == 24 and b[3, 1] == 24
    # equal channels are a gray frame (a thermal video stored as BGR): intensity bins
    g = np.repeat(np.arange(0, 256, 16, dtype=np.uint8)[None, :, None], 3, axis=2)
    bg, ng = colour_bin_image(g)
    assert ng == 16 and np.array_equal(bg[0], np.arange(16))
    # float gray in [0, 1] is scaled to 0–255
    bf, _ = colour_bin_image(np.linspace(0, 1, 16, dtype=np.float32)[None])
    assert bf[0, 0] == 0 and bf[0, -1] == 15


def test_signatures_separate_colours_and_hellinger_bounds():
    img = np.full((SIZE[1], SIZE[0], 3), 90, np.uint8)
    _paint(img, 1.0, 300.0, (0, 0, 230))     # red person
    _paint(img, 2.5, 300.0, (230, 0, 0))     # blue person
    _paint(img, 4.0, 300.0, (0, 0, 230))     # another red one
    fs = FrameSignatures(CENTRE, SIZE)
    s = fs.of(img, np.concatenate([_box(1.0, 300), _box(2.5, 300), _box(4.0, 300)]))
    assert s.shape == (3, 2 * 32)
    np.testing.assert_allclose((s ** 2).sum(axis=1), 1.0, atol=1e-6)   # square roots of unit-sum histograms
    d = hellinger(s, s)
    # the two red boxes differ only by how the pixel grid splits them into halves
    assert d[0, 2] < 0.01 and d[0, 1] > 0.99 and d[1, 2] > 0.99
    assert np.all(np.diag(d) < 0.01) and np.all((d >= 0) & (d <= 1))
    # a box outside the image or with no pixels gives an empty signature, and NaN distances
    e = fs.of(img, np.array([[1.0, 0.01, 900.0, 901.0], [1.0, 0.1, 50.0, 40.0]]))
    assert not e.any() and np.isnan(hellinger(e, s)).all()
    m = mean_signature(np.concatenate([s[:1], e[:1]]))
    np.testing.assert_allclose(m, s[0], atol=1e-6)  # the empty row is ignored


def test_signature_parts_follow_the_radius():
    # head half one colour, leg half another: swapping them changes the signature (two radial parts)
    img = np.zeros((SIZE[1], SIZE[0], 3), np.uint8)
    _paint(img, 1.0, 280.0, (0, 0, 230), half_l=20.0)
    _paint(img, 1.0, 320.0, (0, 230, 0), half_l=20.0)
    img2 = np.zeros_like(img)
    _paint(img2, 1.0, 280.0, (0, 230, 0), half_l=20.0)
    _paint(img2, 1.0, 320.0, (0, 0, 230), half_l=20.0)
    fs = FrameSignatures(CENTRE, SIZE)
    a, b = fs.of(img, _box(1.0, 300)), fs.of(img2, _box(1.0, 300))
    assert hellinger(a, b)[0, 0] > 0.9
    # a single-part histogram would not tell them apart
    half = a.shape[1] // 2
    merged = lambda s: np.sqrt(s[0, :half] ** 2 + s[0, half:] ** 2)
    assert abs(float(merged(a) @ merged(b)) - 1.0) < 0.01


def test_signature_rotation_invariant():
    # rotating the frame by 90° about the centre (exact, no interpolation) and the box with it: same signature
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (SIZE[1], SIZE[0], 3), dtype=np.uint8)
    centre = ((SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2)
    fs = FrameSignatures(centre, SIZE)
    box = np.array([[0.7, 0.3, 150.0, 260.0]])
    rot = np.ascontiguousarray(np.rot90(img, k=-1))  # clockwise on screen = +90° in the image's theta
    b2 = box.copy()
    b2[0, 0] += math.pi / 2
    d = hellinger(fs.of(img, box), fs.of(rot, b2))[0, 0]
    assert d < 0.03


def _frames_with_people(people, colours, frames):
    out = {}
    for f in frames:
        img = np.full((SIZE[1], SIZE[0], 3), 80, np.uint8)
        for p, c in zip(people, colours):
            pos = p(f)
            if pos is not None:
                _paint(img, pos[0], pos[1], c)
        out[f] = img
    return out


def _meet_and_turn_back():
    # two people walk towards each other along one circle, meet at θ = 1 and each turns back: constant-velocity
    # motion predicts that they cross, so geometry alone hands each one's track to the other
    def a(f):
        return (1.0 - 0.012 * abs(f - 30) - 0.02, 300.0)

    def b(f):
        return (1.0 + 0.012 * abs(f - 30) + 0.02, 300.0)

    return a, b


@pytest.mark.parametrize("seed", [0, 1])
def test_people_meeting_and_turning_back_keep_ids_with_signatures(seed):
    a, b = _meet_and_turn_back()
    frames = range(60)
    det = make_dets([a, b], frames, rng=np.random.default_rng(seed), jitter=0.01)
    imgs = _frames_with_people([a, b], [(0, 0, 230), (230, 120, 0)], frames)
    cfg = TrackConfig(seed=seed)

    def run(identity, c=cfg):
        ident = DetectionSignatures(imgs.get, CENTRE, SIZE) if identity else None
        tr = track_sequence(det, c, CENTRE, frames=frames, identity=ident)
        return ids_of_person(tr, a, frames, tol=15), ids_of_person(tr, b, frames, tol=15)

    (ia, ca), (ib, cb) = run(True)
    assert len(ia) == 1 and len(ib) == 1 and ia != ib, (ia, ib)
    assert ca >= 55 and cb >= 55
    # without the signatures the same detections swap the two (the case this cue is for)
    (ja, _), (jb, _) = run(False)
    assert not (len(ja) == 1 and len(jb) == 1 and ja != jb), (ja, jb)
    # the online signature term alone is not enough: the offline crossing test, by motion only, would take the
    # meeting for a crossing and swap the identities back
    (ka, _), (kb, _) = run(True, TrackConfig(seed=seed, cross_identity=0.0))
    assert not (len(ka) == 1 and len(kb) == 1 and ka != kb), (ka, kb)


def test_identity_is_off_without_frames_and_with_zero_weights():
    a, b = _meet_and_turn_back()
    frames = range(60)
    det = make_dets([a, b], frames, rng=np.random.default_rng(0), jitter=0.01)
    imgs = _frames_with_people([a, b], [(0, 0, 230), (230, 120, 0)], frames)
    plain = track_sequence(det, TrackConfig(), CENTRE, frames=frames)
    off = track_sequence(det, TrackConfig(identity_weight=0.0, cross_identity=0.0), CENTRE, frames=frames,
                         identity=DetectionSignatures(imgs.get, CENTRE, SIZE))
    assert np.array_equal(plain, off)
    # a source without the frames (None) leaves the tracker geometric too
    none = track_sequence(det, TrackConfig(), CENTRE, frames=frames,
                          identity=DetectionSignatures(lambda f: None, CENTRE, SIZE))
    assert np.array_equal(plain, none)


@pytest.mark.parametrize("key,value", [("identity_weight", -1.0), ("identity_rate", 1.5), ("identity_isolation", -0.5),
                                       ("cross_identity", -0.1), ("cross_identity_max_len", 0)])
def test_identity_config_validated(key, value):
    with pytest.raises(ConfigError, match=key):
        TrackConfig(**{key: value})


def _handover():
    # person a walks anticlockwise and leaves the view at frame 30; person b appears at frame 34 just where a
    # would be by then and walks on the same way: one track fragment each, which the motion test would join
    def a(f):
        return (1.0 + 0.01 * f, 300.0) if f < 30 else None

    def b(f):
        return (1.0 + 0.01 * f, 300.0) if f >= 34 else None

    return a, b


@pytest.mark.parametrize("same_colour", [False, True])
def test_fragments_of_different_people_are_not_merged(same_colour):
    a, b = _handover()
    frames = range(64)
    det = make_dets([a, b], frames, rng=np.random.default_rng(3), jitter=0.005)
    colours = [(0, 0, 230), (0, 0, 230) if same_colour else (230, 120, 0)]
    imgs = _frames_with_people([a, b], colours, frames)
    cfg = TrackConfig()
    ids = {}
    for name, ident in (("plain", None), ("identity", DetectionSignatures(imgs.get, CENTRE, SIZE))):
        tr = track_sequence(det, cfg, CENTRE, frames=frames, identity=ident)
        ia, ca = ids_of_person(tr, a, frames, tol=15)
        ib, cb = ids_of_person(tr, b, frames, tol=15)
        assert len(ia) == 1 and len(ib) == 1 and ca >= 28 and cb >= 28
        ids[name] = (ia, ib)
    assert ids["plain"][0] == ids["plain"][1]                 # geometry alone: one id for two people
    if same_colour:
        assert ids["identity"][0] == ids["identity"][1]       # a look-alike is still merged (motion decides)
    else:
        assert ids["identity"][0] != ids["identity"][1]       # a different look keeps its own id


def test_offline_signatures_work_with_the_online_term_off():
    # identity_weight 0 turns the association term off, not the signatures the offline crossing test reads
    a, b = _meet_and_turn_back()
    frames = range(60)
    det = make_dets([a, b], frames, rng=np.random.default_rng(0), jitter=0.01)
    imgs = _frames_with_people([a, b], [(0, 0, 230), (230, 120, 0)], frames)
    ident = DetectionSignatures(imgs.get, CENTRE, SIZE)
    track_sequence(det, TrackConfig(identity_weight=0.0), CENTRE, frames=frames, identity=ident)
    assert ident.n_frames == 60
    rows = np.zeros(1, dtype=[("frame", int), ("theta", float), ("dtheta", float), ("r_in", float),
                              ("r_out", float)])
    rows[0] = (10, *_box(*a(10))[0])
    assert ident.rows(rows).any()


def test_someone_else_next_to_a_track_is_born_at_once():
    # b appears the frame after a leaves, just where a would be: the identity gate keeps b off a's track, and b's
    # detections are not taken for duplicates of a's (still confirmed, coasting) track either, so b is tracked from
    # its first frames rather than after a's track has died
    def a(f):
        return (1.0 + 0.01 * f, 300.0) if f < 30 else None

    def b(f):
        return (1.0 + 0.01 * f, 300.0) if f >= 31 else None

    frames = range(64)
    det = make_dets([a, b], frames, rng=np.random.default_rng(4), jitter=0.005)
    imgs = _frames_with_people([a, b], [(0, 0, 230), (230, 120, 0)], frames)
    tr = track_sequence(det, TrackConfig(), CENTRE, frames=frames, identity=DetectionSignatures(imgs.get, CENTRE, SIZE))
    ia, ca = ids_of_person(tr, a, frames, tol=15)
    ib, cb = ids_of_person(tr, b, frames, tol=15)
    assert len(ia) == 1 and len(ib) == 1 and ia != ib
    assert ca >= 29 and cb >= 32  # b: 33 frames
