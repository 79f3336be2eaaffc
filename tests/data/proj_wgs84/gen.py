#!/usr/bin/python3
"""Frozen WGS84 reference vectors from PROJ's `cct` (proj-bin 9.1.1). Own code; only invents inputs.

Writes proj_wgs84.json. Deterministic (random.Random(20261213)). Run: /usr/bin/python3 gen.py
"""
import json, random, subprocess

def cct(args, rows):
    inp = "".join(" ".join(repr(float(v)) for v in r) + "\n" for r in rows)
    out = subprocess.run(["cct", "-d", "15"] + args, input=inp, capture_output=True, text=True, check=True).stdout
    res = []
    for line in out.strip().splitlines():
        f = line.split()
        res.append([float(f[0]), float(f[1]), float(f[2])])
    assert len(res) == len(rows)
    return res

rng = random.Random(20261213)
geo = [
    [0.0, 0.0, 0.0], [90.0, 0.0, 0.0], [180.0, 0.0, 0.0], [-90.0, 0.0, 0.0],  # (lon, lat, h)
    [0.0, 90.0, 0.0], [0.0, -90.0, 0.0], [45.0, 89.9999, 1000.0], [-120.0, 45.0, -500.0],
    [18.4, -33.9, 20000.0], [8.5417, 47.3769, 408.0], [139.7, 35.7, 1.0e6], [-75.0, 12.0, 2.0e7],
]
for _ in range(40):
    geo.append([rng.uniform(-180, 180), rng.uniform(-90, 90), rng.uniform(-500, 20000)])
cart = ["+proj=cart", "+ellps=WGS84"]
ecef = cct(cart, geo)
back = cct(["-I"] + cart, ecef)

origin = [8.5417, 47.3769, 408.0]  # lon, lat, h (deg, deg, m)
topo_in = [[origin[0], origin[1], origin[2]]]
for dist_km in (1, 10, 50, 200):
    for _ in range(4):
        # random direction, offset in degrees roughly dist_km away
        az = rng.uniform(0, 360)
        import math
        dlat = dist_km / 111.2 * math.cos(math.radians(az))
        dlon = dist_km / (111.2 * math.cos(math.radians(origin[1]))) * math.sin(math.radians(az))
        topo_in.append([origin[0] + dlon, origin[1] + dlat, rng.uniform(-500, 20000)])
topo = cct(["+proj=pipeline", "+step", "+proj=cart", "+ellps=WGS84", "+step", "+proj=topocentric",
            "+ellps=WGS84", f"+lon_0={origin[0]!r}", f"+lat_0={origin[1]!r}", f"+h_0={origin[2]!r}"], topo_in)

doc = {
    "about": "WGS84 geodetic <-> ECEF and ECEF -> topocentric ENU from PROJ cct 9.1.1 (proj-bin 9.1.1-1+b1), "
             "cct -d 15. Inputs invented by gen.py (seed 20261213); every output is what cct printed. See README.md.",
    "geodetic_to_ecef": {"pipeline": "+proj=cart +ellps=WGS84",
                         "input_lon_lat_deg_h_m": geo, "ecef_m": ecef},
    "ecef_to_geodetic": {"pipeline": "cct -I +proj=cart +ellps=WGS84",
                         "input_ecef_m": ecef, "lon_lat_deg_h_m": back},
    "topocentric": {"pipeline": "+proj=pipeline +step +proj=cart +ellps=WGS84 +step +proj=topocentric +ellps=WGS84 "
                                "+lon_0 +lat_0 +h_0 (the origin)",
                    "origin_lon_lat_deg_h_m": origin, "input_lon_lat_deg_h_m": topo_in, "enu_m": topo},
}
with open("proj_wgs84.json", "w") as f:
    json.dump(doc, f, indent=1)
    f.write("\n")
