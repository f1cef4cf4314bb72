"""The vehicle FMU's variables, and the vehicle it builds from their values: shared by the FMU
(bundled as ``pcsim_vehicle_interface``) and a host that checks parameters before the FMU
sees them (:func:`problems`).

Self-contained on purpose (no import of the model or the track module): the caller passes
the two modules, ``vehicle_fmu.model`` and ``vehicle_fmu.track`` on a host,
``pcsim_vehicle_model`` and ``pcsim_vehicle_track`` inside the FMU, so the FMU never falls
back on a host's copy (docs/references/fmi_notes.md, "Slave module names are global").

Interface (fixed with the master): inputs ``position_m`` (the pantograph mount's
position along the line at the step's start) and ``roof_force_N`` (optional: the
pantograph's force on the roof, downward positive); outputs ``roof_z_m``, ``roof_vz_m_s``
(upward), ``roof_y_m``, ``roof_vy_m_s`` (to the left) at the mount.
"""

from __future__ import annotations

import math
from dataclasses import fields

_MEANING = {
    "m_body": "car body mass",
    "I_body_pitch": "car body pitch inertia",
    "I_body_roll": "car body roll inertia",
    "I_body_yaw": "car body yaw inertia",
    "m_bogie": "bogie frame mass",
    "I_bogie_pitch": "bogie frame pitch inertia",
    "k_pz": "primary vertical stiffness per axle box",
    "c_pz": "primary vertical damping per axle box",
    "k_sz": "secondary vertical stiffness per air spring",
    "c_sz": "secondary vertical damping per side per bogie",
    "k_py": "primary lateral stiffness per axle box",
    "c_py": "primary lateral damping per axle box",
    "k_sy": "secondary lateral stiffness per side per bogie",
    "c_sy": "secondary lateral damping per side per bogie",
    "L_c": "half distance between the bogie centres",
    "L_t": "half the bogie wheelbase",
    "b_s": "half lateral spacing of the air springs",
    "h_s": "height of the body's centre of gravity above the secondary lateral springs",
    "mount_x": "pantograph mount forward of the body centre (negative: behind it)",
    "mount_height": "pantograph mount above the body's centre of gravity",
}


def _unit(name: str) -> str:
    if name.startswith("m_"):
        return "kg"
    if name.startswith("I_"):
        return "kg*m2"
    if name.startswith("k_"):
        return "N/m"
    if name.startswith("c_"):
        return "N*s/m"
    return "m"


def vehicle_parameters(model) -> dict[str, tuple[float, str, str]]:
    """name -> (start, unit, meaning) of the car's parameters (``model.VehicleParams``)."""
    d = model.VehicleParams()
    return {f.name: (float(getattr(d, f.name)), _unit(f.name), _MEANING[f.name])
            for f in fields(d)}


# name -> (start, unit, meaning, type); type "Real", "Integer" or "String"
TRACK_PARAMETERS = {
    "track_spectrum": (1, "", "track irregularity: 0 flat, 1 German high-speed low "
                       "disturbance, 2 German high-speed high disturbance", "Integer"),
    "track_seed": (0, "", "seed of the generated irregularity (same seed, same track)",
                   "Integer"),
    "track_length_m": (8192.0, "m", "period of the generated irregularity", "Real"),
    "track_dx_m": (0.25, "m", "grid spacing of the generated irregularity", "Real"),
    "track_wavelength_min_m": (1.0, "m", "shortest wavelength generated", "Real"),
    "track_wavelength_max_m": (120.0, "m", "longest wavelength generated", "Real"),
    "track_scale": (1.0, "", "factor on the generated irregularity's amplitude", "Real"),
    "track_file": ("", "", "a measured profile (text: x_m z_m y_m per line, equal steps) "
                   "used instead of the generated one; empty: generate", "String"),
    "initial_speed_m_s": (0.0, "m/s", "speed over the first step (later steps take it from "
                          "the last two positions)", "Real"),
}
# name -> (unit, meaning, index into VehicleSim.roof())
OUTPUTS = {
    "roof_z_m": ("m", "vertical displacement of the pantograph mount, upward", 0),
    "roof_vz_m_s": ("m/s", "vertical velocity of the pantograph mount, upward", 1),
    "roof_y_m": ("m", "lateral displacement of the pantograph mount, to the left", 2),
    "roof_vy_m_s": ("m/s", "lateral velocity of the pantograph mount, to the left", 3),
}
INPUTS = {
    "position_m": ("m", "position of the pantograph mount along the line at the step's "
                   "start (the wheelsets are read behind and ahead of it)"),
    "roof_force_N": ("N", "force of the pantograph on the roof at the mount, downward "
                     "positive (0 = none)"),
}


def _track_args(values: dict, track) -> tuple[str, dict]:
    code = values.get("track_spectrum", TRACK_PARAMETERS["track_spectrum"][0])
    name = track.SPECTRUM_CODES.get(int(code)) if float(code) == int(code) else None
    if name is None:
        raise ValueError(f"track_spectrum = {code!r}: must be one of "
                         + ", ".join(f"{k} ({v})" for k, v in track.SPECTRUM_CODES.items()))
    g = {k: values.get(k, TRACK_PARAMETERS[k][0]) for k in TRACK_PARAMETERS}
    return name, dict(spectrum=name, seed=int(g["track_seed"]),
                      length_m=float(g["track_length_m"]), dx_m=float(g["track_dx_m"]),
                      wavelength_min_m=float(g["track_wavelength_min_m"]),
                      wavelength_max_m=float(g["track_wavelength_max_m"]),
                      scale=float(g["track_scale"]))


def problems(values: dict, model, track) -> list[str]:
    """Every problem with parameter values ``values`` (name -> value; missing names take
    their start values), one message each naming the parameter; the track file is not read.
    """
    vp = vehicle_parameters(model)
    out = [f"parameter '{k}': no such parameter" for k in values
           if k not in vp and k not in TRACK_PARAMETERS]
    try:
        p = model.VehicleParams(**{k: float(values[k]) for k in vp if k in values})
        out += [f"parameter {m}" for m in p.validate()]
    except (TypeError, ValueError) as exc:
        out.append(f"vehicle parameters: {exc}")
    try:
        name, args = _track_args(values, track)
        if name != "flat" and not values.get("track_file"):
            track.check_generate_args(**args)
    except (TypeError, ValueError) as exc:
        out.append(f"parameter {exc}")
    v0 = values.get("initial_speed_m_s", 0.0)
    if not (isinstance(v0, (int, float)) and math.isfinite(v0)):
        out.append(f"parameter initial_speed_m_s = {v0!r}: must be a finite number")
    return out


def make_profile(values: dict, track):
    """The track profile the parameter values ask for (file, generated or flat)."""
    path = values.get("track_file") or ""
    if path:
        return track.read_profile(path)
    name, args = _track_args(values, track)
    if name == "flat":
        return track.flat()
    return track.generate(**args)


def make_sim(values: dict, model, track):
    """The ``model.VehicleSim`` of parameter values ``values``.

    Raises
    ------
    ValueError
        With every problem (:func:`problems`), or the track file's.
    """
    bad = problems(values, model, track)
    if bad:
        raise ValueError("; ".join(bad))
    vp = vehicle_parameters(model)
    p = model.VehicleParams(**{k: float(values[k]) for k in vp if k in values})
    return model.VehicleSim(p, make_profile(values, track),
                            float(values.get("initial_speed_m_s", 0.0)))
