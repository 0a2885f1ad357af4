// Reference box [0,1] x [0,H] of fegran, structured, graded toward the elastic wall x = 0.
//
// Same x-nodes as fegran.base.mesh.graded_box: gmsh's "Progression r" gives node i at
// (r^i - 1)/(r^n - 1); with r = exp(beta/nx) this is (exp(beta s) - 1)/(exp(beta) - 1),
// s = i/nx, i.e. fegran.base.mesh.grade(s, beta).  Keep H = 1 (the reference square): the
// solver maps y = Delta*eta in its forms, so one mesh serves every Delta.
//
//   gmsh -2 box_graded.geo -o box_graded.msh [-setnumber nx 64 -setnumber ny 32 -setnumber beta 3]
//   python meshes/msh2xdmf.py box_graded.msh            # -> box_graded.xdmf (meshio, no gmsh needed)
//
// Physical tags: surface 1 = box; curves 1 = driving wall x = 1 (fegran.steady.problem.DRIVING_WALL),
// 2 = side walls y = 0 and y = H, 3 = elastic wall x = 0.
DefineConstant[ nx = {64, Name "cells in x"}, ny = {32, Name "cells in y"},
                beta = {3.0, Name "grading toward x = 0 (0 = uniform)"}, H = {1.0, Name "height"} ];

Point(1) = {0, 0, 0};
Point(2) = {1, 0, 0};
Point(3) = {1, H, 0};
Point(4) = {0, H, 0};
Line(1) = {1, 2};     // bottom, x: 0 -> 1
Line(2) = {2, 3};     // driving wall
Line(3) = {4, 3};     // top, x: 0 -> 1 (same direction as the bottom, same progression)
Line(4) = {1, 4};     // elastic wall
Curve Loop(1) = {1, 2, -3, -4};
Plane Surface(1) = {1};

r = (beta > 0) ? Exp(beta/nx) : 1;
Transfinite Curve{1, 3} = nx + 1 Using Progression r;
Transfinite Curve{2, 4} = ny + 1;
// "Alternate" flips the diagonal from cell to cell; fegran's own mesh uses crossed
// diagonals (exactly mirror-symmetric about y = H/2, which gmsh's transfinite meshes are not).
Transfinite Surface{1} Alternate;

Physical Surface("box", 1) = {1};
Physical Curve("driving_wall", 1) = {2};
Physical Curve("side_walls", 2) = {1, 3};
Physical Curve("elastic_wall", 3) = {4};
