use clap::Parser;

// glibc malloc was about 15% of the server's CPU on the tick path (dozens of small, short-lived
// allocations per request, freed on another worker); mimalloc's per-thread pages cost less.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[tokio::main]
async fn main() -> std::process::ExitCode {
    let cli = cpmem::cli::Cli::parse();
    match cpmem::cli::run(cli).await {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
