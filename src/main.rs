//! flexsense: the scenario runner (placeholder until the runner issue lands).
fn main() {
    println!("flexsense runner: not yet implemented");
}
