use clap::Parser;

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
