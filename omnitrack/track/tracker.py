"""Multi-person track management shared by both trackers, and the polar particle-filter tracker.

Per frame: predict every track; associate the frame's detections to tracks with the Hungarian method
(``scipy.optimize.linear_sum_assignment``) on a gated cost; update the matched tracks; age the others; start
tentative tracks from the unmatched detections.

Lifecycle: *tentative* → *confirmed* after ``birth_k`` matched detections (at most ``birth_misses`` misses in
between, else dropped); a confirmed track missing ``death_m`` frames in a row becomes *lost* (not output) and is kept
``reid_window`` more frames, during which it can be re-associated by its predicted position and keeps its id.

Output (offline, a batch stage sees the whole sequence): with ``emit_tentative`` a confirmed track also reports the
frames it spent tentative; with ``fill_gaps`` its missed frames are reported once it is re-associated, interpolated
in polar coordinates between the boxes on both sides (without it, predictions are output while misses < death_m).
The polar tracker then refines the whole table offline (:mod:`omnitrack.track.offline`); kalman-xy does not.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geometry import angle_diff, from_polar, wrap_angle
from ..io.tables import TRACK_DTYPE
from .likelihood import DetectionLikelihood, person_size, polar_offsets
from .motion import radial_map
from .particle_filter import ParticleFilter

TENTATIVE, CONFIRMED, LOST, REACQUIRING = "tentative", "confirmed", "lost", "reacquiring"
_BIG = 1e6


@dataclass
class Track:
    key: int                      # internal, in creation order
    model: object                 # the per-track filter
    dtheta: float                 # smoothed polar box angular width
    length: float                 # smoothed radial length r_out − r_in
    score: float                  # smoothed detection probability
    status: str = TENTATIVE
    track_id: int | None = None   # public id, given at confirmation (1, 2, …)
    hits: int = 1
    misses: int = 0
    last_frame: int = -1          # last frame with a matched detection
    last_box: tuple = ()          # output box at last_frame
    rows: list = field(default_factory=list)   # rows produced while tentative / reacquiring (emitted at confirmation)
    reacq_hits: int = 0           # matches since a lost track was re-associated
    ident: np.ndarray | None = None  # identity signature template (:mod:`omnitrack.track.identity`), when frames are read


class _Manager:
    """Association and lifecycle; subclasses give the per-track model and the cost."""

    def __init__(self, cfg, centre):
        self.cfg = cfg
        self.centre = (float(centre[0]), float(centre[1]))
        self.tracks: list[Track] = []
        self._next_key = 0
        self._next_id = 1
        self._rows: list[tuple] = []
        self.identity = None   # a DetectionSignatures (PolarTracker with frames), else None
        self._sig = None       # this frame's detection signatures (M, D), or None
        self._isolated = None  # (M,) bool: no other detection of the frame within identity_isolation

    # --- subclass hooks -----------------------------------------------------------------------------------------
    def new_model(self, box, prob, frame):
        raise NotImplementedError

    def cost(self, tracks, boxes) -> np.ndarray:
        """(T, M) association cost, ``np.inf`` where gated out."""
        raise NotImplementedError

    def estimate_box(self, track) -> tuple:
        raise NotImplementedError

    def observe(self, frame: int) -> None:
        """Called once per frame after every track's prediction, before association (frame-wide observations)."""

    def coast(self, t: Track, frame: int, boxes: np.ndarray) -> None:
        """Track ``t`` got no detection this frame (``boxes``: the frame's detections, prob >= min_prob, after
        the matched tracks were updated); called before its miss count and status are advanced."""
        t.model.miss(frame)

    # --- per frame ----------------------------------------------------------------------------------------------
    def step(self, frame: int, boxes, probs) -> None:
        cfg = self.cfg
        boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
        probs = np.asarray(probs, dtype=float).reshape(-1)
        keep = probs >= cfg.min_prob
        boxes, probs = boxes[keep], probs[keep]
        for t in self.tracks:
            t.model.predict(frame)
        self.observe(frame)
        self._frame_signatures(frame, boxes)
        # two-stage association (ByteTrack): every track against the high-score detections, then the confirmed
        # tracks left over against the low-score ones; only high-score detections start tracks
        high = probs >= cfg.birth_prob
        matched_t, matched_d = self._associate(list(range(len(self.tracks))), np.flatnonzero(high), boxes)
        if (~high).any():
            mt0 = set(matched_t)
            rest = [i for i, t in enumerate(self.tracks) if i not in mt0 and t.status == CONFIRMED]
            mt2, md2 = self._associate(rest, np.flatnonzero(~high), boxes)
            matched_t, matched_d = matched_t + mt2, matched_d + md2
        used = ~high
        used[matched_d] = True
        mt = set(matched_t)
        for ti, di in zip(matched_t, matched_d):
            self._matched(self.tracks[ti], frame, boxes[di], probs[di], di)
        survivors = []
        for i, t in enumerate(self.tracks):
            if i not in mt:
                self.coast(t, frame, boxes)
                t.misses += 1
                if t.status == TENTATIVE and t.misses > cfg.birth_misses:
                    continue
                if t.status == REACQUIRING:  # the re-identification did not hold: back to lost, drop its rows
                    t.status, t.rows, t.reacq_hits = LOST, [], 0
                    t.misses = frame - t.last_frame
                if t.status == CONFIRMED and t.misses >= cfg.death_m:
                    t.status = LOST
                if t.status == LOST and frame - t.last_frame >= cfg.death_m + cfg.reid_window:
                    continue
                if t.status == CONFIRMED and not cfg.fill_gaps:
                    self._emit(t, frame, self.estimate_box(t))
            survivors.append(t)
        self.tracks = survivors
        # births from unmatched detections (not on top of a confirmed track: duplicates)
        free = np.flatnonzero(~used)
        if len(free):
            conf = [t for t in self.tracks if t.status == CONFIRMED]
            if conf:
                # a detection that looks like somebody else (identity gate) is no duplicate of the track
                cc = self.cost(conf, boxes[free]) + self._identity_cost(conf, free, gate_only=True)
                dup = np.any(np.isfinite(cc) & (cc < cfg.birth_suppress), axis=0)
                free = free[~dup]
            for j in free:
                self._birth(frame, boxes[j], probs[j], j)

    def _associate(self, ti, di, boxes) -> tuple[list, list]:
        """Hungarian matching of tracks ``ti`` (indices into self.tracks) to detections ``di`` on the gated cost;
        returns matched (track index, detection index) lists."""
        from scipy.optimize import linear_sum_assignment

        if not len(ti) or not len(di):
            return [], []
        cfg = self.cfg
        tracks = [self.tracks[i] for i in ti]
        c = self.cost(tracks, boxes[di]) + self._identity_cost(tracks, di)
        pen = np.array([cfg.miss_penalty * min(t.misses, 20) + (0.01 if t.status == TENTATIVE else 0.0)
                        for t in tracks])
        c = c + pen[:, None]
        finite = np.isfinite(c)
        if not finite.any():
            return [], []
        ri, ci = linear_sum_assignment(np.where(finite, c, _BIG))
        ok = finite[ri, ci]
        return [ti[k] for k in ri[ok]], [int(di[k]) for k in ci[ok]]

    # --- identity signatures ------------------------------------------------------------------------------------
    def _frame_signatures(self, frame: int, boxes: np.ndarray) -> None:
        self._sig = self._isolated = None
        if self.identity is None or not len(boxes):  # (the offline tests use the signatures even at weight 0)
            return
        sig = self.identity.detections(frame, boxes)
        if sig is None:
            return
        self._sig = sig
        xy = from_polar(boxes[:, 0], 0.5 * (boxes[:, 2] + boxes[:, 3]), self.centre)
        w, length = person_size(boxes, self.cfg.min_size_px)
        size = np.hypot(w, length) / np.sqrt(2.0)
        d = np.linalg.norm(xy[:, None] - xy[None], axis=2) / (0.5 * (size[:, None] + size[None]))
        np.fill_diagonal(d, np.inf)
        self._isolated = d.min(axis=1) >= self.cfg.identity_isolation if len(boxes) > 1 else np.ones(1, bool)

    def _identity_cost(self, tracks, di, gate_only: bool = False) -> np.ndarray | float:
        """(T, M) identity term of the association cost: ``identity_weight`` × the Hellinger distance between the
        track's template and the detection's signature (a neutral 0.3 where either is missing); ``inf`` (gated
        out) where the distance exceeds ``identity_gate`` and the detection is isolated (``identity_isolation``).
        ``gate_only``: 0 instead of the weighted distance."""
        w = self.cfg.identity_weight
        if self._sig is None or w <= 0:
            return 0.0
        from .identity import hellinger

        sig = self._sig[np.asarray(di, dtype=int)]
        out = np.full((len(tracks), len(sig)), 0.3)
        for k, t in enumerate(tracks):
            if t.ident is not None:
                out[k] = hellinger(t.ident[None], sig)[0]
        out = np.where(np.isfinite(out), out, 0.3)
        # a detection that looks like somebody else is no continuation of the track, however close; not applied to
        # a detection with another one nearby (two people close together: its box mixes their pixels)
        gated = (out > self.cfg.identity_gate) & self._isolated[np.asarray(di, dtype=int)][None, :]
        return np.where(gated, np.inf, 0.0 if gate_only else w * out)

    def _update_identity(self, t: Track, det_index) -> None:
        if self._sig is None or det_index is None:
            return
        s = self._sig[int(det_index)]
        if not s.any():
            return
        if t.ident is None:
            t.ident = s.astype(float)
        elif self._isolated[int(det_index)]:  # two people close together: their boxes mix, keep the template
            a = self.cfg.identity_rate
            m = (1 - a) * t.ident ** 2 + a * s.astype(float) ** 2
            t.ident = np.sqrt(m / m.sum())

    def _birth(self, frame, box, prob, det_index=None):
        cfg = self.cfg
        t = Track(key=self._next_key, model=self.new_model(box, prob, frame), dtheta=float(box[1]),
                  length=float(box[3] - box[2]), score=float(prob), last_frame=frame)
        self._update_identity(t, det_index)
        self._next_key += 1
        t.last_box = self.estimate_box(t)
        t.rows.append((frame, t.last_box, t.score))
        if cfg.birth_k <= 1:
            self._confirm(t)
        self.tracks.append(t)

    def _matched(self, t: Track, frame, box, prob, det_index=None):
        cfg = self.cfg
        self._update_identity(t, det_index)
        a = cfg.size_smoothing
        t.dtheta = (1 - a) * t.dtheta + a * float(box[1])
        t.length = (1 - a) * t.length + a * float(box[3] - box[2])
        t.score = (1 - a) * t.score + a * float(prob)
        t.model.update(frame, box, prob, after_miss=t.misses > 0)
        gap = frame - t.last_frame
        t.hits += 1
        t.misses = 0
        new_box = self.estimate_box(t)
        if t.status == TENTATIVE:
            t.rows.append((frame, new_box, t.score))
            if t.hits >= cfg.birth_k:
                self._confirm(t)
        elif t.status in (LOST, REACQUIRING):
            # a lost track's re-identification must pass the birth test (birth_k matches in a row) before its
            # rows are output, so a stray false positive inside the gate cannot revive it
            t.status = REACQUIRING
            t.reacq_hits += 1
            t.rows.append((frame, new_box, t.score))
            if t.reacq_hits >= cfg.birth_k:
                self._flush_reacquired(t)
            return
        else:
            t.status = CONFIRMED
            if _fills(cfg, gap):
                for k in range(1, gap):
                    self._emit(t, t.last_frame + k, _interp_box(t.last_box, new_box, k / gap))
            self._emit(t, frame, new_box)
        t.last_frame = frame
        t.last_box = new_box

    def _flush_reacquired(self, t: Track):
        prev = (t.last_frame, t.last_box)
        for fr, bx, sc in t.rows:
            g = fr - prev[0]
            if _fills(self.cfg, g):
                for k in range(1, g):
                    self._emit(t, prev[0] + k, _interp_box(prev[1], bx, k / g), sc)
            self._emit(t, fr, bx, sc)
            prev = (fr, bx)
        t.last_frame, t.last_box = prev
        t.rows, t.reacq_hits, t.status = [], 0, CONFIRMED

    def _confirm(self, t: Track):
        t.status = CONFIRMED
        t.track_id = self._next_id
        self._next_id += 1
        rows = t.rows if self.cfg.emit_tentative else t.rows[-1:]
        if self.cfg.fill_gaps and self.cfg.emit_tentative:
            prev = None
            for fr, bx, sc in rows:
                if prev is not None and fr - prev[0] > 1:
                    g = fr - prev[0]
                    for k in range(1, g):
                        self._emit(t, prev[0] + k, _interp_box(prev[1], bx, k / g), sc)
                self._emit(t, fr, bx, sc)
                prev = (fr, bx)
        else:
            for fr, bx, sc in rows:
                self._emit(t, fr, bx, sc)
        t.rows = []

    def _emit(self, t: Track, frame, box, score=None):
        self._rows.append((int(frame), int(t.track_id), *map(float, box), float(t.score if score is None else score)))

    # --- whole sequence -----------------------------------------------------------------------------------------
    def run(self, detections: np.ndarray, frames=None) -> np.ndarray:
        """Track a whole detections table; returns a tracks table (TRACK_DTYPE) sorted by frame then id.

        ``frames`` is the iterable of frame indices to step through (default: first to last detected frame), so
        frames without detections still age the tracks.
        """
        det = np.asarray(detections)
        order = np.argsort(det["frame"], kind="stable")
        det = det[order]
        if frames is None:
            frames = range(int(det["frame"].min()), int(det["frame"].max()) + 1) if len(det) else range(0)
        fr = det["frame"]
        allbox = np.stack([det["theta"], det["dtheta"], det["r_in"], det["r_out"]], axis=1) if len(det) else \
            np.zeros((0, 4))
        for f in frames:
            lo, hi = np.searchsorted(fr, f, "left"), np.searchsorted(fr, f, "right")
            self.step(int(f), allbox[lo:hi], det["prob"][lo:hi])
        return self.finish(self.table(), det, frames)

    def finish(self, tab: np.ndarray, detections: np.ndarray, frames) -> np.ndarray:
        """The output table from the forward pass's: tracks whose mean score (the running detection posterior)
        is below ``min_track_prob`` — or ``birth_prob`` when that is lower: a lower birth threshold accepts weaker
        tracks — are dropped (:func:`omnitrack.track.offline.drop_weak_tracks`)."""
        from .offline import drop_weak_tracks

        cfg = self.cfg
        return drop_weak_tracks(tab, min(float(getattr(cfg, "min_track_prob", 0.0)), float(cfg.birth_prob)))

    def table(self) -> np.ndarray:
        rows = sorted(self._rows, key=lambda r: (r[0], r[1]))
        out = np.zeros(len(rows), dtype=TRACK_DTYPE)
        if not rows:
            return out
        a = np.array(rows, dtype=float)
        out["frame"] = a[:, 0].astype(np.int64)
        out["track_id"] = a[:, 1].astype(np.int64)
        out["theta"], out["dtheta"], out["r_in"], out["r_out"] = a[:, 2], a[:, 3], a[:, 4], a[:, 5]
        xy = from_polar(a[:, 2], 0.5 * (a[:, 4] + a[:, 5]), self.centre)
        out["x"], out["y"] = xy[:, 0], xy[:, 1]
        out["score"] = a[:, 6]
        return out


def _fills(cfg, gap: int) -> bool:
    """Whether a gap of ``gap`` frames between two output rows of one track is filled by interpolation
    (``fill_gaps``, and at most ``fill_max_gap`` missing frames unless that is 0)."""
    return bool(cfg.fill_gaps and gap > 1 and (cfg.fill_max_gap <= 0 or gap - 1 <= cfg.fill_max_gap))


def _interp_box(a, b, s: float) -> tuple:
    th = wrap_angle(a[0] + s * angle_diff(b[0], a[0]))
    return (float(th),) + tuple(float((1 - s) * x + s * y) for x, y in zip(a[1:], b[1:]))


def _box_from(theta, r, dtheta, length):
    half = 0.5 * length
    rin = max(r - half, 0.0)
    return (float(wrap_angle(theta)), float(dtheta), float(rin), float(rin + length if r - half < 0 else r + half))


class _PolarModel:
    def __init__(self, mgr: "PolarTracker", box, prob, frame):
        self.mgr = mgr
        cfg = mgr.cfg
        w, length = person_size(box, cfg.min_size_px)
        rm = 0.5 * (box[2] + box[3])
        self.pf = ParticleFilter(float(box[0]), float(rm), float(w[0]), float(length[0]), cfg, mgr.rng, mgr.radial,
                                 motion=mgr.motion)
        self.dtheta = float(box[1])
        self.est = None
        self.app = None  # (frame, posterior (N,) or None) set by PolarTracker.observe

    def predict(self, frame):
        self.pf.predict()
        self.est = None

    def estimate(self):
        if self.est is None:
            self.est = self.pf.estimate()
        return self.est

    def update(self, frame, box, prob, after_miss=False):
        cfg = self.mgr.cfg
        w, length = person_size(box, cfg.min_size_px)
        a = cfg.size_smoothing
        self.pf.width = (1 - a) * self.pf.width + a * float(w[0])
        self.pf.length = (1 - a) * self.pf.length + a * float(length[0])
        self.dtheta = float(box[1])
        det = DetectionLikelihood(box[None], [prob], cfg.obs_sigma, cfg.obs_size_sigma, cfg.obs_floor,
                                  cfg.min_size_px)
        lik = det(frame, self.pf.windows())
        peak = det.peak
        p = self._posterior(frame) if cfg.appearance_seen < 1.0 else None
        # the appearance counts only when the model sees something person-like somewhere in the cloud: a posterior
        # ~0 everywhere (a look the model does not know) would otherwise rank the particles by noise
        app = self.appearance_term(frame) if p is not None and cfg.appearance_seen < 1.0 \
            and float(p.max()) >= cfg.appearance_seen else None
        if app is not None:
            lik = lik * app
            peak *= float(app.max())  # the trouble test then measures how well the cloud covers the detection
        self.pf.update(lik, peak=peak)
        if after_miss and self.pf.last_max_lik < cfg.lik_low:
            # the cloud does not cover the associated detection after misses: re-seed it there,
            # keeping the velocity estimate
            self.pf.reseed(float(box[0]), 0.5 * float(box[2] + box[3]))
        self.est = None

    def miss(self, frame, boxes=None):
        """No associated detection this frame: the appearance alone updates the cloud where it sees a person (best
        particle's posterior >= appearance_min; elsewhere it would pull the cloud onto clutter), else the cloud
        coasts on the motion model.

        The posterior is not identity-specific: it is high on *any* person. So with ``appearance_exclusion`` a
        particle within the association gate of one of the frame's detections ``boxes`` gets no appearance support:
        the association decided this track is not at any detection, so the person the posterior sees there is
        someone else (explained away by that detection).
        """
        cfg = self.mgr.cfg
        term = None
        p = self._posterior(frame)
        if p is not None:
            if cfg.appearance_exclusion and boxes is not None and len(boxes):
                p = np.where(self._near_detections(boxes), 0.0, p)
            if float(p.max()) >= cfg.appearance_min:
                term = np.clip(p, 1e-6, 1.0) ** cfg.kappa
        self.pf.update(term)
        self.est = None

    def _near_detections(self, boxes) -> np.ndarray:
        """(N,) bool: the particle's window centre lies within the association gate of one of ``boxes`` (the
        tracker's cost: offsets in the mean of the track's and the detection's person size)."""
        cfg = self.mgr.cfg
        win = self.pf.windows()
        rm_p = 0.5 * (win[:, 2] + win[:, 3])
        b = np.asarray(boxes, dtype=float).reshape(-1, 4)
        dw, dl = person_size(b, cfg.min_size_px)
        rm = 0.5 * (b[:, 2] + b[:, 3])
        tt, dd = polar_offsets(win[:, 0, None], rm_p[:, None], b[None, :, 0], rm[None])
        wn = 0.5 * (self.pf.width + dw[None])
        ln = 0.5 * (self.pf.length + dl[None])
        return np.any(np.hypot(tt / wn, dd / ln) <= cfg.gate, axis=1)

    def _posterior(self, frame):
        app = self.mgr.appearance
        if app is not None and (self.app is None or self.app[0] != frame):
            # not scored up front (PolarTracker.observe skips it when only missed tracks use the appearance):
            # score this track's particle windows now
            v = app(frame, self.pf.windows())
            self.app = (frame, None if v is None else np.asarray(v, dtype=float).reshape(-1))
        if self.app is None or self.app[0] != frame or self.app[1] is None:
            return None
        p = self.app[1]
        if len(p) != self.pf.n:
            raise RuntimeError(f"appearance gave {len(p)} values for {self.pf.n} particles")
        return p

    def appearance_term(self, frame):
        """The appearance factor ``clip(P, 1e-6, 1)^κ`` of the posterior P at this frame's particles (from
        :meth:`PolarTracker.observe`), or None without an appearance observation."""
        p = self._posterior(frame)
        if p is None:
            return None
        return np.clip(p, 1e-6, 1.0) ** self.mgr.cfg.kappa


class PolarTracker(_Manager):
    """The rotational-kinematics particle-filter tracker (``tracker: polar-pf``).

    ``centre`` is the camera centre (cx, cy); ``camera`` (optional) a parametric camera with ``ray_angle`` /
    ``radius_of_angle`` (then the state's radial coordinate is the elevation angle); ``appearance`` (optional) an
    :class:`~omnitrack.track.likelihood.AppearanceLikelihood`; ``rng`` defaults to ``default_rng(cfg.seed)``.
    """

    def __init__(self, cfg, centre, camera=None, appearance=None, rng: np.random.Generator | None = None,
                 identity=None):
        super().__init__(cfg, centre)
        from .motion import RotationalMotion

        self.identity = identity if max(cfg.identity_weight, cfg.cross_identity, cfg.merge_identity) > 0 else None

        self.radial = radial_map(camera)
        self.motion = RotationalMotion(cfg, self.radial)
        self.appearance = appearance
        self.rng = rng if rng is not None else np.random.default_rng(cfg.seed)

    def new_model(self, box, prob, frame):
        return _PolarModel(self, box, prob, frame)

    def run(self, detections: np.ndarray, frames=None) -> np.ndarray:
        """The forward pass (:meth:`_Manager.run`), then the offline refinement of :mod:`omnitrack.track.offline`
        when enabled: backward / forward extension through low-score detections (``extend_*``), offline births of
        intermittently scored people (``seed_*``), crossing swaps undone (``cross_*``), fragments merged
        (``merge_*``)."""
        if frames is not None and not isinstance(frames, range):
            frames = list(frames)  # iterated twice
        return super().run(detections, frames)

    def finish(self, tab: np.ndarray, detections: np.ndarray, frames) -> np.ndarray:
        """The offline refinement, then the weak-track rule of :meth:`_Manager.finish` on the refined tracks."""
        cfg = self.cfg
        if cfg.extend_tracks or cfg.merge_fragments or cfg.resolve_crossings or cfg.seed_min_hits > 0:
            from .offline import refine

            det = np.asarray(detections)
            det = det[det["prob"] >= min(cfg.min_prob, cfg.extend_min_prob)] if len(det) else det
            n = (max(frames) + 1) if frames is not None and len(frames) else None
            tab = refine(tab, det, cfg, self.centre, n, identity=self.identity)
        return super().finish(tab, detections, frames)

    def observe(self, frame: int) -> None:
        """Score every particle window of every track with the appearance term, in one call when it has ``batch``
        (one integral histogram per frame, one describe call)."""
        app = self.appearance
        if app is None or not self.tracks or self.cfg.appearance_seen >= 1.0:
            return  # the appearance then only bridges misses: scored lazily, for the tracks that miss
        wins = [t.model.pf.windows() for t in self.tracks]
        if hasattr(app, "batch"):
            vals = app.batch(frame, wins)
            vals = [None] * len(wins) if vals is None else vals
        else:
            vals = []
            for w in wins:
                v = app(frame, w)
                vals.append(None if v is None else np.asarray(v, dtype=float).reshape(-1))
        for t, v in zip(self.tracks, vals):
            t.model.app = (frame, v)

    def coast(self, t: Track, frame: int, boxes: np.ndarray) -> None:
        t.model.miss(frame, boxes)

    def estimate_box(self, t: Track) -> tuple:
        e = t.model.estimate()
        return _box_from(e["theta"], e["r"], t.dtheta, t.length)

    def cost(self, tracks, boxes) -> np.ndarray:
        cfg = self.cfg
        est = [t.model.estimate() for t in tracks]
        th = np.array([e["theta"] for e in est])
        r = np.array([e["r"] for e in est])
        tw = np.array([t.model.pf.width for t in tracks])
        tl = np.array([t.model.pf.length for t in tracks])
        dw, dl = person_size(boxes, cfg.min_size_px)
        rm = 0.5 * (boxes[:, 2] + boxes[:, 3])
        tt, dd = polar_offsets(th[:, None], r[:, None], boxes[None, :, 0], rm[None])
        wn = 0.5 * (tw[:, None] + dw[None])
        ln = 0.5 * (tl[:, None] + dl[None])
        d = np.hypot(tt / wn, dd / ln)
        gate = np.minimum(cfg.gate + cfg.gate_growth * np.array([t.misses for t in tracks], float), cfg.gate_max)
        return np.where(d <= gate[:, None], d, np.inf)


def make_tracker(cfg, centre, camera=None, appearance=None, rng=None, identity=None):
    """The tracker named by ``cfg.tracker`` (``identity``: a DetectionSignatures over the frames, polar-pf only:
    the SORT-like baseline stays geometry-only)."""
    if cfg.tracker == "kalman-xy":
        from .kalman_xy import KalmanXYTracker

        return KalmanXYTracker(cfg, centre)
    return PolarTracker(cfg, centre, camera=camera, appearance=appearance, rng=rng, identity=identity)


def track_sequence(detections: np.ndarray, cfg, centre, camera=None, appearance=None, frames=None,
                   rng: np.random.Generator | None = None, identity=None) -> np.ndarray:
    """Detections table → tracks table with the tracker ``cfg.tracker`` (a pure function of its inputs)."""
    return make_tracker(cfg, centre, camera, appearance, rng, identity).run(detections, frames)


__all__ = ["PolarTracker", "Track", "make_tracker", "track_sequence", "TENTATIVE", "CONFIRMED", "LOST"]
