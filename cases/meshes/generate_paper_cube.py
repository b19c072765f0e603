# Writes cases/meshes/paper_cube_343.msh (Gmsh 4.1 ASCII): the paper's TNT cube (Fan & Li
# 2016, §4.2) as a structured mesh of 30 x 30 x 30 hexahedra with 31 x 31 x 31 nodes, graded
# along each axis: 7 nodes across the centred charge of side a = 4 mm (spacing a/6), 12 equal
# intervals between the charge and each face (1.0833 mm). The 6 x 6 x 6 elements of the charge
# are physical group 2 ("tnt"), the rest 1 ("soil"). The node coordinates are computed with
# the same floating-point operations as pdsph's graded lattice (src/grading.rs, axis_nodes),
# so cases/tnt_cube.toml and this mesh give the same particles (tests/suite/mesh_import.rs).
L, a, core_nodes, outer = 0.03, 0.004, 7, 12
lo, hi, clo, chi = -L / 2, L / 2, -a / 2, a / 2


def axis_nodes():
    n = core_nodes - 1
    cdx = (chi - clo) / n
    below = [(clo - lo) / outer] * outer
    above = [(hi - chi) / outer] * outer
    x, acc = [lo], lo
    for iv in below[:-1]:
        acc += iv
        x.append(acc)
    x += [chi if i == n else clo + i * cdx for i in range(n + 1)]
    acc = chi
    for j, iv in enumerate(above):
        acc += iv
        x.append(hi if j + 1 == len(above) else acc)
    return x


xs = axis_nodes()
m = len(xs)  # 31
c0 = outer  # first node of the charge
def nid(i, j, k): return (i * m + j) * m + k  # 0-based, z fastest (pdsph's lattice order)
nodes = [(xs[i], xs[j], xs[k]) for i in range(m) for j in range(m) for k in range(m)]
els = {1: [], 2: []}
for i in range(m - 1):
    for j in range(m - 1):
        for k in range(m - 1):
            inside = all(c0 <= c < c0 + core_nodes - 1 for c in (i, j, k))
            c = [nid(i, j, k), nid(i + 1, j, k), nid(i + 1, j + 1, k), nid(i, j + 1, k)]
            c += [x + 1 for x in c]
            els[2 if inside else 1].append(c)
out = ["$MeshFormat", "4.1 0 8", "$EndMeshFormat",
       "$PhysicalNames", "2", '3 1 "soil"', '3 2 "tnt"', "$EndPhysicalNames",
       "$Entities", "0 0 0 2",
       "1 %r %r %r %r %r %r 1 1 0" % (lo, lo, lo, hi, hi, hi),
       "2 %r %r %r %r %r %r 1 2 0" % (clo, clo, clo, chi, chi, chi),
       "$EndEntities",
       "$Nodes", "1 %d 1 %d" % (len(nodes), len(nodes)), "3 1 0 %d" % len(nodes)]
out += [str(n + 1) for n in range(len(nodes))]
out += ["%r %r %r" % x for x in nodes]
out += ["$EndNodes", "$Elements"]
ne = sum(len(v) for v in els.values())
out.append("2 %d 1 %d" % (ne, ne))
eid = 1
for tag in (1, 2):
    out.append("3 %d 5 %d" % (tag, len(els[tag])))
    for c in els[tag]:
        out.append(" ".join(str(x) for x in [eid] + [n + 1 for n in c]))
        eid += 1
out += ["$EndElements"]
open("cases/meshes/paper_cube_343.msh", "w").write("\n".join(out) + "\n")
