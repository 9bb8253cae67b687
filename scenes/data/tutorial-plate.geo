// A 0.05 m x 0.1 m plate (a quarter of a biaxial specimen) meshed with 4 six-node triangles.
W = 0.05;  // width [m]
H = 0.10;  // height [m]
Point(1) = {0, 0, 0};
Point(2) = {W, 0, 0};
Point(3) = {W, H, 0};
Point(4) = {0, H, 0};
Line(1) = {1, 2};   // bottom
Line(2) = {2, 3};   // right
Line(3) = {3, 4};   // top
Line(4) = {4, 1};   // left
Curve Loop(1) = {1, 2, 3, 4};
Plane Surface(1) = {1};
// The faces a scene names are physical groups of lines; the cells a physical surface.
Physical Curve("bottom") = {1};
Physical Curve("right") = {2};
Physical Curve("top") = {3};
Physical Curve("left") = {4};
Physical Surface("plate") = {1};
// Tiny on purpose (4 cells): two squares, each split along a diagonal.
// For an unstructured mesh delete the three Transfinite lines and set Mesh.MeshSizeMax = 0.02;
Transfinite Curve{1, 3} = 2;   // bottom, top: one segment
Transfinite Curve{2, 4} = 3;   // right, left: two segments
Transfinite Surface{1};
Mesh.ElementOrder = 2;   // six-node triangles (T6); 1 gives T3
