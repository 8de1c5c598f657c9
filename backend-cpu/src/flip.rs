//! FLIP solver on the CPU (issue 3): placeholder.
