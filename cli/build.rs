// The same rpaths as the library's tests get (see ../build.rs), for the `critic` binary.
include!("../build.rs");
