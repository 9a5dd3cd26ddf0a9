# Nothing but the floor: free motion tests.
name: empty
floor_z: -0.93
objects: []
