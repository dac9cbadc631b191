use clap::Parser;

fn main() {
    let cli = biofacenet::cli::Cli::parse();
    if let Err(e) = biofacenet::cli::run(cli) {
        eprintln!("error: {e}");
        std::process::exit(e.exit_code());
    }
}
