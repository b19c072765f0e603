# Writes cases/meshes/block.msh (Gmsh 4.1 ASCII) and block.vtu (VTK XML, ASCII): a cube of
# side 0.03 m centred at the origin, 10 x 10 x 10 hexahedra (h = 3 mm); the middle 2 x 2 x 2
# elements are the charge (physical group 2 "tnt"), the rest soil (1 "soil").
n, L = 10, 0.03
h = L / n
def nid(i, j, k): return (i * (n + 1) + j) * (n + 1) + k  # 0-based, z fastest
def coord(i): return -L / 2 + i * h
nodes = [(coord(i), coord(j), coord(k)) for i in range(n + 1) for j in range(n + 1) for k in range(n + 1)]
els = {1: [], 2: []}
for i in range(n):
    for j in range(n):
        for k in range(n):
            tag = 2 if all(4 <= c <= 5 for c in (i, j, k)) else 1
            # bottom face (z = k) counter-clockwise in x-y, then the top face
            c = [nid(i, j, k), nid(i + 1, j, k), nid(i + 1, j + 1, k), nid(i, j + 1, k)]
            c += [x + 1 for x in c]
            els[tag].append(c)
f = lambda x: ("%.6g" % x) if abs(x) > 1e-15 else "0"
out = ["$MeshFormat", "4.1 0 8", "$EndMeshFormat",
       "$PhysicalNames", "2", '3 1 "soil"', '3 2 "tnt"', "$EndPhysicalNames",
       "$Entities", "0 0 0 2",
       "1 -0.015 -0.015 -0.015 0.015 0.015 0.015 1 1 0",
       "2 -0.003 -0.003 -0.003 0.003 0.003 0.003 1 2 0",
       "$EndEntities",
       "$Nodes", "1 %d 1 %d" % (len(nodes), len(nodes)), "3 1 0 %d" % len(nodes)]
out += [str(a + 1) for a in range(len(nodes))]
out += [" ".join(f(c) for c in x) for x in nodes]
out += ["$EndNodes", "$Elements"]
ne = sum(len(v) for v in els.values())
out.append("2 %d 1 %d" % (ne, ne))
eid = 1
for tag in (1, 2):
    out.append("3 %d 5 %d" % (tag, len(els[tag])))
    for c in els[tag]:
        out.append(" ".join(str(x) for x in [eid] + [a + 1 for a in c]))
        eid += 1
out += ["$EndElements"]
open("cases/meshes/block.msh", "w").write("\n".join(out) + "\n")
# the same mesh as a .vtu, tags in the cell-data array "material"
cells = [(c, t) for t in (1, 2) for c in els[t]]
v = ['<?xml version="1.0"?>',
     '<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian">',
     '<UnstructuredGrid>',
     '<Piece NumberOfPoints="%d" NumberOfCells="%d">' % (len(nodes), len(cells)),
     '<Points><DataArray type="Float64" NumberOfComponents="3" format="ascii">']
v += [" ".join(f(c) for c in x) for x in nodes]
v += ['</DataArray></Points>', '<Cells>', '<DataArray type="Int64" Name="connectivity" format="ascii">']
v += [" ".join(str(a) for a in c) for c, _ in cells]
v += ['</DataArray>', '<DataArray type="Int64" Name="offsets" format="ascii">',
      " ".join(str(8 * (k + 1)) for k in range(len(cells))), '</DataArray>',
      '<DataArray type="UInt8" Name="types" format="ascii">', " ".join("12" for _ in cells), '</DataArray>',
      '</Cells>', '<CellData Scalars="material">', '<DataArray type="Int32" Name="material" format="ascii">',
      " ".join(str(t) for _, t in cells), '</DataArray>', '</CellData>', '</Piece>', '</UnstructuredGrid>', '</VTKFile>']
open("cases/meshes/block.vtu", "w").write("\n".join(v) + "\n")
