"""FE run outputs (solver.fe.output): history CSV, meshio fields (VTU + PVD, XDMF), PNG."""

import numpy as np
import pytest

from solver.fe import ExplicitSettings, FEModel, box_mesh, load_fe_soil, read_history, run


@pytest.fixture(scope="module")
def soil():
    return load_fe_soil("chapter5_soil.toml").material()


def _model(soil):
    mesh = box_mesh(np.linspace(0, 0.04, 5), np.linspace(0, 0.02, 3), np.linspace(-0.04, 0, 5))
    model = FEModel(mesh, [soil], gravity=(0.0, 0.0, -9.81))
    model.fix("zmin")
    model.symmetry("xmin")
    model.symmetry("ymin")
    model.prescribe_velocity("zmax", "z", lambda t: -0.5 * min(t / 1e-3, 1.0), name="top")
    model.probe("top", "zmax")
    return mesh, model


@pytest.mark.parametrize("fmt", ["vtu", "xdmf"])
def test_history_fields_and_png(fmt, soil, tmp_path):
    import meshio
    mesh, model = _model(soil)
    st = ExplicitSettings(t_end=4e-3, field_interval=1e-3, history_interval=2e-4,
                          output_dir=tmp_path, name="run", field_format=fmt, progress=False)
    r = run(model, st)
    hist = read_history(r.files["history"])
    cols = list(hist)
    assert cols[0] == "time_s"
    assert all(c in ("step", "balance_error") or c.rsplit("_", 1)[-1] in ("s", "J", "N", "m")
               for c in cols)
    # the CSV holds what the run returned
    assert np.allclose(hist["top_RF_z_N"], r.history["top_RF_z_N"], rtol=1e-9)
    assert hist["time_s"][-1] == pytest.approx(4e-3)
    assert hist["top_u_z_m"][-1] == pytest.approx(r.u[mesh.node_sets["zmax"], 2].mean(),
                                                  rel=1e-9)
    if fmt == "vtu":
        pvd = r.files["fields"].read_text()
        assert pvd.count("<DataSet") == 5                        # t = 0, 1, 2, 3, 4 ms
        last = meshio.read(tmp_path / "run_fields" / "run_0004.vtu")
        u, cell = last.point_data["displacement"], last.cell_data
    else:
        with meshio.xdmf.TimeSeriesReader(str(r.files["fields"])) as rd:
            pts, cells = rd.read_points_cells()
            assert rd.num_steps == 5
            t, pdat, cdat = rd.read_data(rd.num_steps - 1)
        u, cell = pdat["displacement"], cdat
    assert np.allclose(u, r.u)
    assert np.allclose(cell["plastic_volumetric_strain"][0], r.state[:, 1])
    sig = cell["stress"][0]
    assert np.allclose(sig, r.sig)
    assert np.allclose(cell["pressure"][0], -sig[:, :3].mean(axis=1))
    png = r.files["png"]
    assert png.is_file() and png.stat().st_size > 10_000
    import matplotlib.image as mpimg
    img = mpimg.imread(png)
    assert img.shape[0] > 300 and np.ptp(img[..., :3]) > 0.5   # not blank
