# A sequential task: an ordered list of action primitives (thesis section 4.3).
string name
PrimitiveSpec[] primitives
