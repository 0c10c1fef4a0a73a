//! The `homer` command line: parses arguments, builds a configuration, calls the library.

mod cli;

fn main() -> std::process::ExitCode {
    homer::memory::keep_large_buffers();
    cli::main()
}
