//! Depth capture and peeling on the CPU (issue 3): placeholder.
