
import numpy as np
import pytest

from omnitrack.camera import AnnulusCamera, MeiCamera, NeighbourhoodMap, get_preset, person_polar_box, stretch
from omnitrack.camera.neighbourhood import world_to_camera
from omnitrack.errors import ArtefactError
from omnitrack.geometry import angle_diff

H_PERSON, W_PERSON = 1.7, 0.5


def distorted_mei(mount, height_m, symmetric=True):
    kw = dict(k1=-0.04, k2=0.004) if symmetric else dict(k1=-0.04, k2=0.004, p1=0.002, p2=-0.001, s=0.4)
    fy = 211.0 if symmetric else 213.0
    return MeiCamera(xi=0.85, fx=211.0, fy=fy, **kw, image_size=(640, 640), centre=(319.5, 319.5),
                     annulus=(25, 307), mount=mount, height_m=height_m)


def cameras(mount, height_m):
    return {
        "mei-distorted": distorted_mei(mount, height_m),
        "parabolic": get_preset("parabolic", mount=mount, height_m=height_m),
        "scaramuzza": get_preset("fisheye", mount=mount, height_m=height_m),
    }


def brute_force_box(cam, D, azimuth, height_m, mount, n_circle=2880, n_height=61):
    """Project a dense sampling of the person's cylinder surface; its polar extent."""
    a = np.linspace(0, 2 * np.pi, n_circle, endpoint=False)
    z = np.linspace(0, H_PERSON, n_height)
    cx = D * np.cos(azimuth) + 0.5 * W_PERSON * np.cos(a)
    cy = D * np.sin(azimuth) + 0.5 * W_PERSON * np.sin(a)
    rho = np.hypot(cx, cy)
    az = np.arctan2(cy, cx)
    pts = world_to_camera(rho[None, :], az[None, :], z[:, None], height_m, mount)
    pix = cam.project(pts)
    assert np.isfinite(pix).all()
    th, r = cam.to_polar(pix)
    axis = cam.to_polar(cam.project(world_to_camera(D, azimuth, 0.5 * H_PERSON, height_m, mount)))[0]
    d = angle_diff(th, axis[0])
    return r.min(), r.max(), d.max() - d.min()


CASES = [("ceiling", 3.0, (0.8, 1.5, 3.0, 6.0)), ("floor", 1.0, (2.5, 4.0, 8.0))]


@pytest.mark.parametrize("mount, height_m, distances", CASES)
@pytest.mark.parametrize("name", ["mei-distorted", "parabolic", "scaramuzza"])
def test_closed_form_and_map_match_brute_force_cylinder(name, mount, height_m, distances):
    cam = cameras(mount, height_m)[name]
    nm = NeighbourhoodMap(cam, person_height=H_PERSON, person_width=W_PERSON)
    checked = 0
    for D in distances:
        for az in (0.3, 2.0, 4.4):
            rin_bf, rout_bf, dth_bf = brute_force_box(cam, D, az, height_m, mount)
            _, dth, rin, rout = person_polar_box(cam, [D], person_height=H_PERSON, person_width=W_PERSON, azimuth=az)
            assert rin[0] == pytest.approx(rin_bf, rel=1e-3)
            assert rout[0] == pytest.approx(rout_bf, rel=1e-3)
            assert dth[0] == pytest.approx(dth_bf, rel=1e-3)
            r0 = 0.5 * (rin_bf + rout_bf)
            lo, hi = nm.table["r0"][[0, -1]]
            if lo <= r0 <= hi:
                m_in, m_out, m_dth = nm.box_at_radius(r0)
                assert m_in == pytest.approx(rin_bf, rel=0.01)
                assert m_out == pytest.approx(rout_bf, rel=0.01)
                assert m_dth == pytest.approx(dth_bf, rel=0.01)
                assert nm.distance_at_radius(r0) == pytest.approx(D, rel=0.01)
                checked += 1
    assert checked >= 3 * len(distances) - 3


def test_asymmetric_distortion_per_azimuth_box_matches_brute_force():
    cam = distorted_mei("ceiling", 3.0, symmetric=False)
    for D in (1.0, 4.0):
        for az in np.linspace(0, 2 * np.pi, 5, endpoint=False):
            bf = brute_force_box(cam, D, az, 3.0, "ceiling")
            _, dth, rin, rout = person_polar_box(cam, [D], azimuth=az, person_height=H_PERSON, person_width=W_PERSON)
            np.testing.assert_allclose([rin[0], rout[0], dth[0]], bf, rtol=0.01)


@pytest.mark.parametrize("mount, height_m", [("ceiling", 3.0), ("floor", 1.0)])
def test_head_direction_follows_mount(mount, height_m):
    cam = get_preset("hyperbolic", mount=mount, height_m=height_m)
    D = 4.0
    feet = cam.to_polar(cam.project(world_to_camera(D, 1.0, 0.0, height_m, mount)))[1][0]
    head = cam.to_polar(cam.project(world_to_camera(D, 1.0, H_PERSON, height_m, mount)))[1][0]
    assert (head > feet) == (mount == "ceiling")


def test_closed_form_thesis_angles_for_a_thin_person():
    """w → 0: r_in/r_out are r(atan2(D, H_c)) and r(atan2(D, H_c − h)), dtheta = 2 asin(w/2D) ≈ 2 atan(w/2D)."""
    cam = get_preset("parabolic")
    g = cam.fx
    D = np.array([1.0, 2.0, 5.0])
    _, dth, rin, rout = person_polar_box(cam, D, person_height=1.7, person_width=1e-4)
    np.testing.assert_allclose(rin, g * np.tan(np.arctan2(D, 3.0) / 2), rtol=1e-4)
    np.testing.assert_allclose(rout, g * np.tan(np.arctan2(D, 3.0 - 1.7) / 2), rtol=1e-4)
    np.testing.assert_allclose(dth, 2 * np.arcsin(0.5e-4 / D), rtol=1e-6)


def test_stretch_matches_thesis_closed_form_and_full_model():
    cam = get_preset("hyperbolic")
    xi, g = cam.xi, cam.fx
    th = np.linspace(0.2, 1.6, 15)
    r = cam.radius_of_angle(th)
    J_rad, J_tan = stretch(cam, r)
    np.testing.assert_allclose(J_rad, g * (1 + xi * np.cos(th)) / (np.cos(th) + xi) ** 2, rtol=1e-6)
    np.testing.assert_allclose(J_tan, g * np.sin(th) / (np.cos(th) + xi), rtol=1e-12)
    J_rad2, J_tan2 = stretch(cam, r, theta=np.linspace(0, 6, 15))
    np.testing.assert_allclose(J_rad2, J_rad, rtol=1e-5)
    np.testing.assert_allclose(J_tan2, J_tan, rtol=1e-5)
    # Scaramuzza: J_rad = (ρ² + f²) / (ρ f' − f) (thesis §3.2, sensor units = pixels when c, d, e = 1, 0, 0)
    fe = get_preset("fisheye")
    rho = np.linspace(10, 300, 12)
    f = fe.f(rho)
    df = np.polynomial.polynomial.polyval(rho, np.polynomial.polynomial.polyder(fe.pol))
    J_rad, J_tan = stretch(fe, rho)
    np.testing.assert_allclose(J_rad, (rho ** 2 + f ** 2) / (rho * df - f), rtol=1e-5)
    np.testing.assert_allclose(J_tan, rho)


def test_radius_range_keeps_whole_box_in_annulus():
    cam = get_preset("hyperbolic")
    nm = NeighbourhoodMap(cam)
    lo, hi = nm.radius_range()
    rin, rout, _ = nm.box_at_radius(np.linspace(lo, hi, 50))
    assert np.all(rin >= cam.annulus[0] - 1e-9) and np.all(rout <= cam.annulus[1] + 1e-9)
    rin, rout, _ = nm.box_at_radius([lo - 2.0, hi + 2.0])
    assert rin[0] < cam.annulus[0] or rout[1] > cam.annulus[1] or np.isnan(rin).any()
    assert np.isnan(nm.box_at_radius([-1.0])[0]).all()


def test_neighbourhood_needs_height():
    cam = get_preset("parabolic", height_m=None)
    with pytest.raises(ArtefactError, match="no height_m"):
        NeighbourhoodMap(cam)
    assert NeighbourhoodMap(cam, height_m=2.5).height_m == 2.5


def test_annulus_camera_size_fit_is_robust_and_serves_the_map():
    rng = np.random.default_rng(0)
    r0 = rng.uniform(40, 260, 200)
    H = 10 + 0.4 * r0 - 4e-4 * r0 ** 2
    dth = 0.6 - 1.5e-3 * r0
    H_obs = H + rng.normal(0, 0.5, r0.size)
    H_obs[:20] += 60  # gross annotation errors
    boxes = np.stack([rng.uniform(0, 6, r0.size), dth + rng.normal(0, 0.003, r0.size), r0 - H_obs / 2,
                      r0 + H_obs / 2], axis=1)
    cam = AnnulusCamera(image_size=(640, 640), centre=(320, 320), annulus=(20, 300)).fit_person_size(boxes)
    np.testing.assert_allclose(cam.size_fit["radial_extent"], [10, 0.4, -4e-4], rtol=0.1, atol=0.6)
    rin, rout, d = cam.person_size([100.0, 200.0])
    np.testing.assert_allclose(rout - rin, 10 + 0.4 * np.array([100, 200]) - 4e-4 * np.array([100, 200]) ** 2,
                               rtol=0.02)
    np.testing.assert_allclose(0.5 * (rin + rout), [100, 200])
    np.testing.assert_allclose(d, 0.6 - 1.5e-3 * np.array([100, 200]), rtol=0.02)
    assert np.isnan(cam.person_size([10.0])[0]).all()  # outside the fitted range
    # plain least squares is dragged by the outliers; the robust fit is not
    ls = np.polynomial.Polynomial.fit(r0, H_obs, 2).convert().coef
    assert abs(np.polynomial.polynomial.polyval(150, ls) - (10 + 60 - 9)) > 3
    nm = NeighbourhoodMap(cam)
    np.testing.assert_array_equal(nm.box_at_radius([150.0])[2], cam.person_size([150.0])[2])
    lo, hi = nm.radius_range()
    assert cam.size_fit["r0_range"][0] <= lo < hi <= cam.size_fit["r0_range"][1]
    with pytest.raises(ArtefactError, match="no size_fit"):
        NeighbourhoodMap(AnnulusCamera(image_size=(64, 64), centre=(32, 32), annulus=(1, 30)))


# --- partly visible people (annulus-clipped boxes) -----------------------------------------------------------------
def test_visible_box_equals_whole_box_when_the_person_is_inside():
    """A person wholly inside the annulus: the clipped box is the whole box (radii exact: the corner generators are
    sampled; width from 33 sampled heights vs the 3 of person_polar_box, so within 1 %), visible share 1."""
    from omnitrack.camera.neighbourhood import person_visible_box

    cam = get_preset("fisheye", mount="ceiling", height_m=3.0)
    D = np.array([0.8, 1.5, 3.0])
    _, dth, rin, rout = person_polar_box(cam, D)
    assert np.all(rout <= cam.annulus[1]) and np.all(rin >= cam.annulus[0])
    _, dth_v, rin_v, rout_v, vis = person_visible_box(cam, D)
    np.testing.assert_allclose(vis, 1.0)
    np.testing.assert_allclose(rin_v, rin, rtol=1e-9)
    np.testing.assert_allclose(rout_v, rout, rtol=1e-9)
    np.testing.assert_allclose(dth_v, dth, rtol=1e-2)


def test_visible_box_is_clipped_to_the_annulus_and_counts_the_imaged_height():
    """A low upward-looking rig: a near person's legs leave the field of view. The box runs from the head to the
    rim, and the visible share is the share of heights the brute-force projection puts inside the annulus."""
    from omnitrack.camera.neighbourhood import person_visible_box

    cam = get_preset("fisheye", mount="floor", height_m=0.8)
    r_min, r_max = cam.annulus
    D = np.array([0.6, 1.0, 2.0])
    _, dth, rin, rout, vis = person_visible_box(cam, D, n_z=201)
    z = np.linspace(0, H_PERSON, 201)
    for k, d in enumerate(D):
        pts = world_to_camera(np.r_[d - 0.25, d + 0.25][:, None] * np.ones(len(z)), 0.0, z[None, :] * np.ones((2, 1)),
                              0.8, "floor")
        _, r = cam.to_polar(cam.project(pts))
        r = r.reshape(2, -1)
        inside = (np.isfinite(r) & (r >= r_min) & (r <= r_max)).any(axis=0)
        assert vis[k] == pytest.approx(inside.mean())
        assert 0.0 < vis[k] < 1.0  # partly visible
        assert rout[k] == pytest.approx(r_max)  # feet beyond the rim
        assert r_min <= rin[k] < rout[k]
        assert rin[k] == pytest.approx(np.nanmin(r), rel=1e-9)  # the head end is the real one


def test_floor_mount_gets_a_non_degenerate_scan_range_with_partly_visible_people():
    """The whole-person table of a low upward-looking rig is a sliver at the horizon; with people half inside the
    annulus counted, the scan covers a wide band, every box inside the annulus, r0 increasing."""
    cam = get_preset("fisheye", mount="floor", height_m=0.8)
    whole = NeighbourhoodMap(cam, H_PERSON, W_PERSON)
    lo_w, hi_w = whole.radius_range(full=True)
    part = NeighbourhoodMap(cam, H_PERSON, W_PERSON, min_visible=0.5)
    t = part.table
    lo, hi = t["r0"][0], t["r0"][-1]
    assert not (hi_w - lo_w > 0.1 * cam.annulus[1])  # the old range: degenerate (NaN or a sliver)
    assert hi - lo > 0.25 * cam.annulus[1]
    assert np.all(t["r_in"] >= cam.annulus[0] - 1e-9) and np.all(t["r_out"] <= cam.annulus[1] + 1e-9)
    assert np.all(np.diff(t["r0"]) > 0)
    with pytest.raises(ArtefactError, match="min_visible"):
        NeighbourhoodMap(cam, H_PERSON, W_PERSON, min_visible=1.5)


def test_low_floor_rig_scans_the_near_branch_of_clipped_people():
    """A 0.94 m upward-looking hyperbolic rig: near people are clipped at the rim and their box centre moves outward
    with distance over a wide band; far, whole people crowd back toward the horizon's radius. The table follows
    the branch spanning the widest radii (the near one), so its boxes are the clipped near people's — checked
    against the brute-force visible box at 1.5, 2 and 3 m — and not the 15-pixel band of distant small people a
    count of geometric distance samples chose."""
    from omnitrack.camera.neighbourhood import person_visible_box

    cam = get_preset("hyperbolic", 1024, "floor", 0.94)
    nm = NeighbourhoodMap(cam, H_PERSON, W_PERSON, min_visible=0.25)
    lo, hi = nm.radius_range(full=False)
    assert hi - lo > 100.0
    D = np.array([1.5, 2.0, 3.0])
    _, dth, rin, rout, vis = person_visible_box(cam, D, person_height=H_PERSON, person_width=W_PERSON)
    assert np.all(vis >= 0.25) and np.all(rout == pytest.approx(cam.annulus[1]))  # clipped at the rim
    r0 = 0.5 * (rin + rout)
    got_in, got_out, got_dth = nm.box_at_radius(r0)
    # the table averages 8 azimuths and interpolates: a few pixels
    np.testing.assert_allclose(got_out - got_in, rout - rin, rtol=0.03)
    np.testing.assert_allclose(got_dth, dth, rtol=0.05)
    np.testing.assert_allclose(nm.distance_at_radius(r0), D, rtol=0.05)


# --- people under the camera (near the mirror axis) -----------------------------------------------------------------
def _imaged_points(cam, D, height_m, mount, n_circle=1440, n_height=121, azimuth=0.0):
    """Dense, independent sampling of the cylinder's side and the head's top disc: polar coordinates of the points
    imaged inside the annulus (a plain double loop over the surface, no vectorised shortcut)."""
    r_min, r_max = cam.annulus
    pts = []
    for z in np.linspace(0.0, H_PERSON, n_height):
        for a in np.linspace(0.0, 2 * np.pi, n_circle, endpoint=False):
            pts.append((D + 0.25 * np.cos(a), 0.25 * np.sin(a), z))
    for rr in (0.0625, 0.125, 0.1875):
        for a in np.linspace(0.0, 2 * np.pi, 360, endpoint=False):
            pts.append((D + rr * np.cos(a), rr * np.sin(a), H_PERSON))
    p = np.asarray(pts)
    rho, az = np.hypot(p[:, 0], p[:, 1]), azimuth + np.arctan2(p[:, 1], p[:, 0])
    th, r = cam.to_polar(cam.project(world_to_camera(rho, az, p[:, 2], height_m, mount)))
    ok = np.isfinite(r) & (r >= r_min) & (r <= r_max)
    return th[ok], r[ok]


@pytest.mark.parametrize("D", [0.1, 0.2, 0.3])
def test_surface_box_of_a_person_under_the_camera_holds_its_imaged_points(D):
    """A person walking under a ceiling catadioptric camera: its tangent generators fall inside the blind disc, so
    the tangent-generator box is undefined (NaN), but the head and far shoulder are imaged around the disc. The
    surface box holds every densely sampled imaged point (to the coarser sampling's tolerance) and is no larger:
    its radial ends are the points' extremes, its angular width their spread about the box's centre."""
    from omnitrack.camera.neighbourhood import person_surface_box, person_visible_box

    cam = distorted_mei("ceiling", 2.9)
    _, dth_t, *_ = person_visible_box(cam, np.array([D]))
    assert np.isnan(dth_t[0])
    theta, dth, rin, rout, vis = (v[0] for v in person_surface_box(cam, np.array([D]), azimuth=0.7))
    th, r = _imaged_points(cam, D, 2.9, "ceiling", azimuth=0.7)
    assert len(r) > 0 and 0.0 < vis < 1.0
    assert rin == pytest.approx(cam.annulus[0])  # the near side is inside the blind disc
    assert rout == pytest.approx(r.max(), rel=2e-3)
    rel = angle_diff(th, theta)
    assert np.abs(rel).max() <= 0.5 * dth + 0.03  # 2° steps on the circle: the arc's ends move fast near the axis
    assert dth == pytest.approx(rel.max() - rel.min(), abs=0.06)


def test_surface_box_equals_the_tangent_box_where_both_exist():
    """Beyond the blind disc the imaged-point box and the tangent-generator box describe the same person: radii to
    the sub-pixel, angular width to the 2° sampling of the circle, the same polar angle, visible share 1."""
    from omnitrack.camera.neighbourhood import person_surface_box, person_visible_box

    for cam in cameras("ceiling", 3.0).values():
        D = np.array([0.6, 1.0, 2.0, 4.0])
        a = person_visible_box(cam, D, azimuth=-1.2)
        b = person_surface_box(cam, D, azimuth=-1.2)
        ok = np.isfinite(a[1])
        assert ok.sum() >= 3
        np.testing.assert_allclose(angle_diff(b[0][ok], a[0][ok]), 0.0, atol=2e-3)
        np.testing.assert_allclose(b[1][ok], a[1][ok], rtol=0.01)
        np.testing.assert_allclose(b[2][ok], a[2][ok], atol=0.02)
        np.testing.assert_allclose(b[3][ok], a[3][ok], atol=0.02)
        np.testing.assert_allclose(b[4][ok], 1.0)


def test_surface_box_of_a_person_on_the_axis_of_a_fisheye_is_the_whole_circle():
    """A fisheye has no blind disc: a person standing on the axis is imaged all around the image centre, its box
    the whole circle (dtheta 2π to the sampling) from the centre outward; a catadioptric rig's blind disc hides such
    a person entirely (no box, visible 0)."""
    from omnitrack.camera.neighbourhood import person_surface_box

    fish = get_preset("fisheye", mount="ceiling", height_m=3.0)
    _, dth, rin, rout, vis = (v[0] for v in person_surface_box(fish, np.array([0.0])))
    assert dth == pytest.approx(2 * np.pi, abs=0.1) and vis == 1.0
    assert rin == pytest.approx(fish.annulus[0], abs=1.0) and rout > 10.0
    cata = distorted_mei("ceiling", 2.9)
    _, dth, _, _, vis = (v[0] for v in person_surface_box(cata, np.array([0.0])))
    assert np.isnan(dth) and vis == 0.0


def test_near_axis_table_extends_the_scan_toward_the_blind_disc_and_keeps_the_rest():
    """``near_axis``: the table starts closer to the axis (people under the camera), its r0 still increasing, and
    beyond the old start it is the old table."""
    cam = distorted_mei("ceiling", 2.9)
    old = NeighbourhoodMap(cam, H_PERSON, W_PERSON, min_visible=0.25)
    new = NeighbourhoodMap(cam, H_PERSON, W_PERSON, min_visible=0.25, near_axis=True)
    (lo0, hi0), (lo1, hi1) = old.radius_range(full=False), new.radius_range(full=False)
    assert lo1 < lo0 - 5.0 and hi1 == pytest.approx(hi0)
    assert np.all(np.diff(new.table["r0"]) > 0)
    r = np.linspace(lo0 + 1.0, hi0 - 1.0, 50)
    for a, b in zip(old.box_at_radius(r), new.box_at_radius(r)):
        np.testing.assert_allclose(b, a, rtol=1e-9)
    rin, rout, dth = new.box_at_radius(np.array([0.5 * (lo1 + lo0)]))
    assert rin[0] == pytest.approx(cam.annulus[0], abs=0.1) and dth[0] > np.pi / 3
    # without min_visible (whole people only) near_axis has nothing to add
    assert not NeighbourhoodMap(cam, H_PERSON, W_PERSON, near_axis=True).near_axis
