// Reference box [0,1] x [0,H], unstructured triangles refined toward the elastic wall x = 0,
// where the dense cluster sits: target size h(x) = h0 + (h1 - h0) x.
//
//   gmsh -2 box_graded_unstructured.geo -o box_unstructured.msh [-setnumber h0 0.005 -setnumber h1 0.05]
//   python meshes/msh2xdmf.py box_unstructured.msh
//
// Physical tags as in box_graded.geo (1 = driving wall x = 1, 2 = side walls, 3 = elastic wall).
DefineConstant[ h0 = {0.005, Name "size at x = 0"}, h1 = {0.05, Name "size at x = 1"},
                H = {1.0, Name "height"} ];

Point(1) = {0, 0, 0};
Point(2) = {1, 0, 0};
Point(3) = {1, H, 0};
Point(4) = {0, H, 0};
Line(1) = {1, 2};
Line(2) = {2, 3};
Line(3) = {3, 4};
Line(4) = {4, 1};
Curve Loop(1) = {1, 2, 3, 4};
Plane Surface(1) = {1};

Field[1] = MathEval;
Field[1].F = Sprintf("%g + (%g - %g)*x", h0, h1, h0);
Background Field = 1;
Mesh.MeshSizeExtendFromBoundary = 0;
Mesh.MeshSizeFromPoints = 0;
Mesh.MeshSizeFromCurvature = 0;

Physical Surface("box", 1) = {1};
Physical Curve("driving_wall", 1) = {2};
Physical Curve("side_walls", 2) = {1, 3};
Physical Curve("elastic_wall", 3) = {4};
