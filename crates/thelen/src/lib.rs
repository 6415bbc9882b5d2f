pub mod dopri5;
