// The same rpaths as the workspace root's (see ../build.rs): the env tests link libpython and libmujoco too.
include!("../build.rs");
